"""Ctrl-C deferral (vtts_jax.progress.interrupt_guard) and the progress line's eta."""

import os
import signal
import time

import pytest

from vtts_jax import progress as pg


def _sigint_from(filename):
    """Send SIGINT to this process from code whose frames look like they are in ``filename``."""
    code = compile("os.kill(os.getpid(), signal.SIGINT)\nfor _ in range(1000): time.sleep(0.001)",
                   filename, "exec")
    exec(code, {"os": os, "signal": signal, "time": time})


def test_sigint_inside_jax_frames_is_deferred_to_the_next_safe_point():
    with pg.interrupt_guard("test", grace_s=60.0):
        _sigint_from(os.path.join(os.sep, "site", "jax", "_src", "fake.py"))  # no exception
        assert pg.interrupt_pending()
        with pytest.raises(KeyboardInterrupt):
            pg.check_interrupt()
        assert not pg.interrupt_pending()
    pg.check_interrupt()  # nothing pending outside the guard


def test_sigint_in_our_own_code_is_raised_at_once():
    with pytest.raises(KeyboardInterrupt), pg.interrupt_guard("test", grace_s=60.0):
        _sigint_from(os.path.join(os.sep, "work", "vtts_jax", "mine.py"))
        raise AssertionError("not interrupted")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_progress_eta_excludes_the_first_chunk(monkeypatch, capsys):
    clock = [0.0]
    monkeypatch.setattr(pg.time, "perf_counter", lambda: clock[0])
    bar = pg.Progress(10, "run")
    clock[0] = 100.0  # the first chunk includes 100 s of compilation
    bar.update(1)
    assert "eta      --" in capsys.readouterr().err
    clock[0] = 101.0  # then 1 s per chunk
    bar.update(1)
    err = capsys.readouterr().err
    assert "elapsed   101.0 s, eta     8.0 s" in err, err
