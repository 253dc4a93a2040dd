"""The ``vtts`` command line: ``vtts run``, ``vtts sweep``, ``vtts forces``, ``vtts mesh``,
``vtts soil``, ``vtts calibrate``.

Each subcommand checks its config file and output path before JAX is imported and validates its
config completely before anything is compiled. Exit status:

* 0: done;
* 2: a bad config value or path: the message names the key (or ``--out``), the value and the
  allowed range;
* 3: the run stopped because its numbers became invalid (NaN/Inf: the time and the place are
  named);
* 1: the system refused (out of memory, disk full, permission denied): one line saying so;
* 130: interrupted (Ctrl-C), at any moment, compilation included; the output folder is left as it
  was and the interrupted run's files are in ``<out>.partial`` (:func:`vtts_jax.io.run_folder`).

:func:`run_command` is the wrapper every subcommand runs under (new subcommands get it from
:func:`main` by setting ``func`` on their parser): these exit statuses, Ctrl-C deferred to safe
points (:func:`vtts_jax.progress.interrupt_guard`), Python warnings printed as one-line notes.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

from vtts_jax.config import ConfigError, SimulationError, load_toml
from vtts_jax.progress import EXIT_INTERRUPTED, hard_exit, interrupt_guard


def _forces(args: argparse.Namespace) -> None:
    from vtts_jax.io import check_output_dir
    from vtts_jax.track.config import check

    # fast checks first: no JAX import for a missing or binary file or a bad value
    check(load_toml(args.config))
    check_output_dir(args.out)
    from vtts_jax.track.cli import run_forces

    run_forces(args.config, args.out)


#: The mesh formats of ``vtts mesh`` (= vtts_jax.soil.mesh.io.SUFFIXES, without importing JAX).
MESH_SUFFIXES = (".vtu", ".xdmf")


def _mesh(args: argparse.Namespace) -> None:
    from vtts_jax.io import check_output_file

    load_toml(args.config)
    check_output_file(args.out, suffixes=MESH_SUFFIXES)
    from vtts_jax.soil.cli import run_mesh

    run_mesh(args.config, args.out)


def _soil(args: argparse.Namespace) -> None:
    from vtts_jax.io import check_output_dir

    load_toml(args.config)
    check_output_dir(args.out)
    from vtts_jax.soil.cli import run_soil

    run_soil(args.config, args.out)


def _run(args: argparse.Namespace) -> None:
    from vtts_jax.io import check_output_dir

    load_toml(args.config)
    check_output_dir(args.out)
    from vtts_jax.response.cli import run_main

    run_main(args.config, args.out)


def _sweep(args: argparse.Namespace) -> None:
    from vtts_jax.io import check_output_dir

    load_toml(args.config)
    check_output_dir(args.out)
    from vtts_jax.response.cli import sweep_main

    sweep_main(args.config, args.out)


def _calibrate(args: argparse.Namespace) -> None:
    from vtts_jax.calibrate.config import check_setup, parse_calibration
    from vtts_jax.calibrate.data import read_frf_csv

    # every check of the config and the data before JAX is imported
    cfg = load_toml(args.config)
    check_setup(cfg, parse_calibration(cfg), read_frf_csv(args.data), Path(args.config).parent)
    from vtts_jax.calibrate.cli import run_calibrate

    run_calibrate(args.config, args.data, args.out, resume=args.resume)


def build_parser() -> argparse.ArgumentParser:
    from vtts_jax import __version__

    parser = argparse.ArgumentParser(
        prog="vtts",
        description="vtts-jax: ground vibration from metro trains in tunnels (vehicle, track, "
                    "tunnel and layered soil), a differentiable JAX simulator. Each command "
                    "takes a TOML config; see README.md and configs/.",
        epilog="exit status: 0 done; 2 a bad config value or path (the message names the key, "
               "the value and the allowed range); 3 the numbers became invalid; 1 the system "
               "refused (memory, disk, permission); 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"vtts-jax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="the main job: ground vibration of a train passage "
                       "(forces, Green's functions, superposition, metrics, report)")
    p.add_argument("config", help="TOML config, e.g. configs/quickstart.toml")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_run)

    p = sub.add_parser("sweep", help="ground vibration over [sweep] speeds x track classes x "
                       "seeds (one Green's-function run, vmapped track model)")
    p.add_argument("config", help="TOML config with a [sweep] table")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_sweep)

    p = sub.add_parser("forces", help="vehicle-track model: wheel-rail and fastener forces")
    p.add_argument("config", help="TOML config, e.g. configs/forces.toml")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_forces)

    p = sub.add_parser("mesh", help="build the tunnel/soil mesh and write it (VTU/XDMF)")
    p.add_argument("config", help="TOML config, e.g. configs/paper/h13.toml")
    p.add_argument("--out", required=True, help="mesh file, .vtu or .xdmf")
    p.set_defaults(func=_mesh)

    p = sub.add_parser("soil", help="3D FE tunnel/soil model: run loads, record receivers")
    p.add_argument("config", help="TOML config, e.g. configs/verification/lamb.toml")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_soil)

    p = sub.add_parser("calibrate", help="fit soil parameters to measured FRFs (optax)")
    p.add_argument("config", help="soil config with [calibration], e.g. "
                   "configs/calibration/mfs_benchmark.toml")
    p.add_argument("--data", required=True, help="FRF csv (f_Hz, point, y_m, re/im/abs_uz)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from OUT/state.npz")
    p.set_defaults(func=_calibrate)
    return parser


def _note(label: str):
    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
        text = " ".join(str(message).split())
        print(f"{label}: note: {text}", file=sys.stderr)

    return show


def run_command(label: str, fn: Callable[[], object], *, exit_on_interrupt: bool = False) -> int:
    """Run ``fn()`` as the command ``label`` and return its exit status (see the module
    docstring). ``exit_on_interrupt``: after a Ctrl-C, end the process with ``os._exit(130)``
    once the message is printed (the ``vtts`` program does: the interpreter's teardown after an
    interrupted XLA computation is what crashed); in-process callers (tests) get 130 back."""
    with warnings.catch_warnings():
        warnings.showwarning = _note(label)
        try:
            with interrupt_guard(label):
                fn()
        except ConfigError as exc:
            print(f"{label}: error: {exc}", file=sys.stderr)
            return 2
        except SimulationError as exc:
            print(f"{label}: error: {exc}", file=sys.stderr)
            return 3
        except KeyboardInterrupt:
            msg = f"{label}: interrupted"
            if exit_on_interrupt:
                hard_exit(msg, EXIT_INTERRUPTED)
            print(f"\n{msg}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except MemoryError:
            print(f"{label}: error: out of memory (the run is too large for this machine: "
                  "shorten it or coarsen it)", file=sys.stderr)
            return 1
        except OSError as exc:
            where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
            print(f"{label}: error: the system refused{where}: {exc.strerror or exc}",
                  file=sys.stderr)
            return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """The ``vtts`` program; ``argv=None`` reads ``sys.argv`` and (being the program itself)
    ends the process at once after a Ctrl-C (:func:`run_command`)."""
    args = build_parser().parse_args(argv)
    return run_command(f"vtts {args.command}", lambda: args.func(args),
                       exit_on_interrupt=argv is None)


if __name__ == "__main__":
    raise SystemExit(main())
