"""Is the Green's record long enough? The band levels' change when the record is cut shorter.

A Green's function ends where its FE run stopped (the energy criterion or ``[response]
max_record``). What it leaves out is its tail, and in a layered soil the tail is the slow
part: the surface layer's resonance and the long waves, so the bands that lose most are the
low ones (docs/response.md, "Is the record long enough?"). No rule in record length alone
says which bands: the loss depends on the soil, the receiver's distance and how much of the
passage's energy a band holds. So every run measures it: the passage is superposed again for
each cut, with each Green's function cut to its first ``fraction`` of samples (zero after), and
each 1/3-octave band's change

    change = max over the cuts and level columns |L(full record) - L(record cut)|   [dB]

is reported per scenario, receiver and band. A band whose level moves by no more than
``tol_db`` when the last quarter or the last eighth of the record is taken away (the default
cuts, 0.75 and 0.875) has settled; one that moves more is flagged ``resolved_by_record =
False`` in ``spectra.csv``. The check measures how fast the level still moves at the record's
end, not the error itself; ``benchmarks/record_check_skill.py`` measures how well it predicts
the error against a longer record.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vtts_jax.response.greens import ARRAYS, Greens

#: the level columns of :func:`~vtts_jax.metrics.receiver_spectra` the check compares
LEVEL_COLUMNS = ("accel_leq_db_re_1e-6_m_s2", "accel_max_db_re_1e-6_m_s2",
                 "velocity_leq_db_re_1e-9_m_s", "velocity_max_db_re_1e-9_m_s")


def cut_greens(greens: Greens, fraction: float) -> Greens:
    """A copy of ``greens`` whose records are zero after their first ``fraction`` (0 < f < 1)
    of samples: the same length, so a passage superposed with it has the same time axis."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction = {fraction!r}: must be in (0, 1)")
    k = max(1, int(round(fraction * greens.t.size)))
    cut = {}
    for name in ARRAYS:
        a = np.array(getattr(greens, name), copy=True)
        a[..., k:] = 0.0
        cut[name] = a
    info = {**greens.info, "cut_at_s": float(greens.t[k - 1])}
    return dataclasses.replace(greens, info=info, **cut)


def level_change(full: dict, cut: dict) -> np.ndarray:
    """(..., n_b) largest |level difference| [dB] over :data:`LEVEL_COLUMNS` of two spectra
    dicts of the same scenarios and receivers. A band with no level in either (-inf dB, e.g.
    a zero history) counts as unchanged."""
    diffs = []
    for k in LEVEL_COLUMNS:
        a, b = np.asarray(full[k], float), np.asarray(cut[k], float)
        with np.errstate(invalid="ignore"):
            d = np.abs(a - b)
        diffs.append(np.where(np.isfinite(a) | np.isfinite(b), d, 0.0))
    out = np.max(diffs, axis=0)
    return np.where(np.isnan(out), np.inf, out)


def record_check(greens: Greens, forces, layout, n_line: int, spectra: dict, *,
                 highpass_hz: float, fmax_valid_hz: float, cuts,
                 tol_db: float) -> dict[str, np.ndarray]:
    """The record check of a superposed passage (see the module docstring).

    ``forces`` and ``layout`` are those the passage was superposed with, ``spectra`` its
    :func:`~vtts_jax.metrics.receiver_spectra` (high-passed at ``highpass_hz``, as the run's).
    ``cuts``: the fractions of the record to cut at (``[metrics] record_check_cuts``);
    ``tol_db``: ``[metrics] record_check_tol_db`` [dB]. Returns ``record_change_db``
    (B, n_rec, n_b) [dB], the largest change over the cuts, and ``resolved_by_record``
    (B, n_rec, n_b) bool, ``change <= tol_db``. Only the line and extra receivers are
    superposed again (not the map), once per cut.
    """
    from vtts_jax.metrics import receiver_spectra
    from vtts_jax.response.band_limit import band_limit
    from vtts_jax.response.passage import superpose_passage

    change = None
    for fr in cuts:
        rec = band_limit(superpose_passage(cut_greens(greens, float(fr)), forces, layout,
                                           float(greens.element_size), n_line, False),
                         highpass_hz)
        dt = float(rec.t[1] - rec.t[0])
        spec = receiver_spectra(dt, rec.line["velocity"], rec.line["acceleration"],
                                fmax_valid_hz=fmax_valid_hz)
        c = level_change(spectra, spec)
        change = c if change is None else np.maximum(change, c)
    return {"record_change_db": change, "resolved_by_record": change <= tol_db}


def not_checked(spectra: dict) -> dict[str, np.ndarray]:
    """The check's columns where there is no Green's record to check (a direct FE run of the
    whole passage, or ``[metrics] record_check = false``): change NaN, every band resolved."""
    shape = np.shape(spectra[LEVEL_COLUMNS[0]])
    return {"record_change_db": np.full(shape, np.nan), "resolved_by_record": np.ones(shape, bool)}


def unresolved_bands(spectra: dict, receiver: int = 0) -> list[float]:
    """Nominal centre frequencies [Hz] of the bands inside the mesh's valid band that the
    record check flags at ``receiver`` in any scenario."""
    bad = ~np.asarray(spectra["resolved_by_record"], bool)[:, receiver, :].all(axis=0)
    sel = bad & np.asarray(spectra["valid"], bool)
    return [float(f) for f in np.asarray(spectra["f_nominal_hz"])[sel]]
