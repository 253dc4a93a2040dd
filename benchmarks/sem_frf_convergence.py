"""Discretisation convergence of the Section 3 benchmark's surface FRFs, 5-80 Hz, y = 0..30 m.

Each run is a `vtts soil` run of a copy of configs/paper/mfs_benchmark.toml with the mesh
(``[mesh] order``, ``element_size``), the dtype and the step fraction changed, and the same
physics in every run:

- a Ricker pulse with f0 = 40 Hz (t0 = 1.5 / f0): >= 4 % of its peak spectrum over 5-80 Hz;
- 16 surface receivers at x = 0, y = 0, 2, ..., 30 m (A is y = 0, B is y = 10 m);
- ``solver.stiffness_damping = "none"``: Rayleigh's alpha M alone (xi = 0.036 at 5 Hz falling
  as 1/f, 0.0022 at 80 Hz). The per-element beta K policy (``stiffness_xi_max``) keeps or drops
  beta K by the element's highest frequency, which changes with the order and the size, so with
  it two meshes would not solve the same equations. The order-N default ("auto") drops the
  soil's beta K too; the weak high-frequency damping is the harder case for dispersion.

``mesh.fmax_hz`` is set to ``--rule-fmax``: it sets only the mesher's size rule (not the
physics), so that a mesh coarser than the 80 Hz rule may be run and measured.

    python benchmarks/sem_frf_convergence.py run --order 6 --element-size 3 --dtype float64 \\
        --rule-fmax 80 --out-dir out/frfconv/n6_h3_f64
    python benchmarks/sem_frf_convergence.py compare --reference out/frfconv/n6_h3_f64 \\
        out/frfconv/n4_h3 out/frfconv/n5_h3_f64 ...

``compare`` writes benchmarks/results/sem_frf_convergence.json (atomic): per run and receiver
the amplitude error [dB] and phase error [deg] of H = U_z / F against the reference per 1 Hz,
their rms / max over 5-40 and 40-80 Hz, the largest |H - H_ref| over the band's rms |H_ref|
(which a notch does not dominate), the highest frequency up to which every receiver is
within 0.5 dB and 5 deg, and each run's wall, step, unknowns and memory from its summary.json.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.calibrate.frf import spectrum  # noqa: E402
from vtts_jax.calibrate.misfit import error_db, phase_error_deg  # noqa: E402
from vtts_jax.io import write_json  # noqa: E402

F0_HZ = 40.0
RECEIVER_Y_M = np.arange(0.0, 31.0, 2.0)
FREQS_HZ = np.arange(5.0, 81.0)
BANDS_HZ = {"5-40": (5.0, 40.0), "40-80": (40.0, 80.0), "5-80": (5.0, 80.0)}
DB_TOL, DEG_TOL = 0.5, 5.0


def _sub(text: str, pattern: str, repl: str) -> str:
    new, n = re.subn(pattern, repl, text, count=1, flags=re.MULTILINE)
    if n != 1:
        raise ValueError(f"mfs_benchmark.toml: no line matching {pattern!r}")
    return new


def config_text(order: int, element_size: float, dtype: str, cfl: float, rule_fmax: float,
                duration: float, dt: str = "auto") -> str:
    """The benchmark config with this run's mesh, dtype, step fraction and the shared physics."""
    text = (ROOT / "configs/paper/mfs_benchmark.toml").read_text()
    text = _sub(text, r"^element_size = .*$", f"element_size = {element_size}\norder = {order}")
    text = _sub(text, r"^fmax_hz = .*$", f"fmax_hz = {rule_fmax}")
    text = _sub(text, r"^duration = .*$",
                f"duration = {duration}\ndtype = \"{dtype}\"\ncfl = {cfl}")
    if dt != "auto":
        # a number: the LTS coarse step itself (a cfl below 1/sqrt(2) runs single rate)
        text = _sub(text, r"^dt = \"auto\"$", f"dt = {float(dt)}")
    text = _sub(text, r"^symmetry_x0 = true$",
                "symmetry_x0 = true\nstiffness_damping = \"none\"")
    text = _sub(text, r"^f0 = .*$", f"f0 = {F0_HZ}")
    text = _sub(text, r"^t0 = .*$", f"t0 = {1.5 / F0_HZ}")
    head, rest = text.split("[[receivers]]", 1)
    tail = rest[rest.index("[[layers]]"):]
    recs = "".join(f"[[receivers]]\nname = \"y{y:02.0f}\"\nx = 0.0\ny = {y}\nz = 0.0\n"
                   for y in RECEIVER_Y_M)
    return head + recs + "\n" + tail


def run(args) -> None:
    out_dir = Path(args.out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    # the config beside the run folder: `vtts soil` replaces its --out folder as a whole
    cfg = out_dir.parent / f"{out_dir.name}.toml"
    cfg.write_text(config_text(args.order, args.element_size, args.dtype, args.cfl,
                               args.rule_fmax, args.duration, args.dt))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vtts_jax.cli", "soil", str(cfg), "--out",
                    str(out_dir)], check=True)
    wall = time.perf_counter() - t0
    # ru_maxrss of the children is the largest child's peak resident set [KiB on Linux]
    rss_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    (out_dir / "run_wall.json").write_text(json.dumps({"run_wall_s": wall,
                                                       "peak_rss_mib": rss_mib}))


def frfs(run_dir: Path) -> tuple[list[str], np.ndarray, dict]:
    """Receiver names, H = U_z / F (P, n_f) [m/N] of the full force, and the run's facts."""
    rec = np.load(run_dir / "receivers.npz")
    resolved = json.loads((run_dir / "config.resolved.json").read_text())
    summary = json.loads((run_dir / "summary.json").read_text())
    dt = float(rec["dt"]) if "dt" in rec else float(resolved["derived"]["dt"])
    uz = np.asarray(rec["displacement"], float)[:, :, 2]
    force = 4.0 * np.asarray(rec["load"], float)  # quarter model: the full force
    h = spectrum(uz.T, dt, FREQS_HZ) / spectrum(force, dt, FREQS_HZ)[None]
    wall = run_dir / "run_wall.json"
    mesh = resolved.get("mesh", {})
    walls = json.loads(wall.read_text()) if wall.exists() else {}
    facts = {"dt_s": dt, "n_steps": int(uz.shape[1]),
             "order": mesh.get("order"), "element_size_m": mesh.get("element_size"),
             "dtype": resolved.get("time", {}).get("dtype"),
             "cfl": resolved.get("time", {}).get("cfl"),
             "run_wall_s": walls.get("run_wall_s"), "peak_rss_mib": walls.get("peak_rss_mib"),
             "time_stepping": resolved["derived"].get("time_stepping"),
             "summary": {k: summary[k] for k in (
                 "setup_time_s", "compile_time_s", "wall_time_s", "wall_time_per_step_s",
                 "million_element_updates_per_s", "mesh")
                 if k in summary}}
    return [str(n) for n in rec["names"]], h, facts


def _within_up_to(db: np.ndarray, ph: np.ndarray) -> float | None:
    """Highest f such that every receiver is within tolerance at every frequency <= f."""
    ok = np.all((np.abs(db) <= DB_TOL) & (np.abs(ph) <= DEG_TOL), axis=0)
    if not ok[0]:
        return None
    bad = np.flatnonzero(~ok)
    return float(FREQS_HZ[-1] if bad.size == 0 else FREQS_HZ[bad[0] - 1])


def compare(args) -> dict:
    ref_names, h_ref, ref_facts = frfs(Path(args.reference))
    out = {"command": "python benchmarks/sem_frf_convergence.py " + " ".join(sys.argv[1:]),
           "f0_hz": F0_HZ, "receiver_y_m": RECEIVER_Y_M, "f_hz": FREQS_HZ,
           "tolerance": {"db": DB_TOL, "deg": DEG_TOL},
           "config_example": config_text(4, 3.0, "float32", 0.9, 40.0, 0.5),
           "reference": {"run_dir": str(args.reference), **ref_facts,
                         "h_re": h_ref.real, "h_im": h_ref.imag, "receivers": ref_names},
           "runs": {}}
    for run_dir in args.runs:
        names, h, facts = frfs(Path(run_dir))
        if names != ref_names:
            raise ValueError(f"{run_dir}: receivers {names} differ from the reference's")
        db, ph = error_db(h, h_ref), phase_error_deg(h, h_ref)
        row = {**facts, "h_re": h.real, "h_im": h.imag, "error_db": db,
               "phase_error_deg": ph, "within_tolerance_up_to_hz": _within_up_to(db, ph),
               "bands": {}}
        for band, (lo, hi) in BANDS_HZ.items():
            m = (FREQS_HZ >= lo) & (FREQS_HZ <= hi)
            # |H - H_ref| over the band's rms |H_ref| at that receiver: an error measure that
            # a notch of |H_ref| (where dB and phase errors are unbounded) does not dominate
            scale = np.sqrt(np.mean(np.abs(h_ref[:, m]) ** 2, axis=1, keepdims=True))
            rel = np.abs(h[:, m] - h_ref[:, m]) / scale
            row["bands"][band] = {
                "max_relative_complex_error_per_receiver": rel.max(axis=1),
                "max_relative_complex_error": float(rel.max()),
                "rms_db_per_receiver": np.sqrt(np.mean(db[:, m] ** 2, axis=1)),
                "max_abs_db": float(np.abs(db[:, m]).max()),
                "rms_deg_per_receiver": np.sqrt(np.mean(ph[:, m] ** 2, axis=1)),
                "max_abs_deg": float(np.abs(ph[:, m]).max())}
        out["runs"][str(run_dir)] = row
        b = row["bands"]
        print(f"{run_dir}: within {DB_TOL} dB / {DEG_TOL} deg at every receiver up to "
              f"{row['within_tolerance_up_to_hz']} Hz; max |dB| / |deg| 5-40 Hz "
              f"{b['5-40']['max_abs_db']:.2f} / {b['5-40']['max_abs_deg']:.1f}, 40-80 Hz "
              f"{b['40-80']['max_abs_db']:.2f} / {b['40-80']['max_abs_deg']:.1f}; max "
              f"|H - H_ref| / rms|H_ref| {b['5-40']['max_relative_complex_error']:.3f} (5-40), "
              f"{b['40-80']['max_relative_complex_error']:.3f} (40-80); "
              f"run {facts['run_wall_s']} s, dt {facts['dt_s']:.3g} s", flush=True)
    write_json(args.json, out)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="one discretisation of the benchmark")
    r.add_argument("--order", type=int, default=4)
    r.add_argument("--element-size", type=float, default=3.0)
    r.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    r.add_argument("--cfl", type=float, default=0.9)
    r.add_argument("--rule-fmax", type=float, default=40.0)
    r.add_argument("--duration", type=float, default=0.5)
    r.add_argument("--dt", default="auto", help="[s] or auto (time.dt)")
    r.add_argument("--out-dir", required=True)
    c = sub.add_parser("compare", help="runs against a reference run")
    c.add_argument("--reference", required=True)
    c.add_argument("runs", nargs="+")
    c.add_argument("--json", default=str(ROOT / "benchmarks/results/sem_frf_convergence.json"))
    args = ap.parse_args(argv)
    run(args) if args.cmd == "run" else compare(args)


if __name__ == "__main__":
    main()
