"""How small may the calibration model of the MFS benchmark be? FRFs at A and B vs the full box.

Each candidate is configs/paper/mfs_benchmark.toml with another box (quarter model), absorbing
layer and record length; its FRFs H = U/F (vtts_jax.calibrate.frf) at the data's frequencies
5-40 Hz are compared with those of the full 100 x 100 x 70 m quarter model (PML, 1.0 s record)
from a `vtts soil` run of the paper config (its receivers.npz):

    vtts soil configs/paper/mfs_benchmark.toml --out out/mfs_full          (once, ~10-40 min)
    python benchmarks/calibration_size.py --full out/mfs_full/receivers.npz

Both at the same record length (0.5, 0.7, 1.0 s; a partial record of the full run counts as
its first steps). Error measure per point: max over 5-40 Hz of |H_cand - H_full| / |H_full|
(complex, so phase counts) and of the amplitude error in dB.
Writes benchmarks/results/calibration_size.json.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.calibrate.data import read_frf_csv  # noqa: E402
from vtts_jax.calibrate.frf import spectrum  # noqa: E402
from vtts_jax.config import load_toml  # noqa: E402
from vtts_jax.io import write_json  # noqa: E402

DATA = ROOT.parent.parent / "shared" / "benchmark" / "mfs_case_frf.csv"
if not DATA.exists():
    DATA = Path("/work/shared/benchmark/mfs_case_frf.csv")

#: (name, quarter-box x length [m], half width y [m], depth [m], absorbing kind, thickness [m])
CANDIDATES = {
    "q30x30x25_damping": (15.0, 15.0, 25.0, "damping", 5.0),
    "q30x30x25_pml": (15.0, 15.0, 25.0, "pml", 5.0),
    "q50x50x40_damping": (25.0, 25.0, 40.0, "damping", 5.0),
    "q50x50x40_pml": (25.0, 25.0, 40.0, "pml", 5.0),
    "q70x70x55_pml": (35.0, 35.0, 55.0, "pml", 5.0),
}


def candidate_config(name: str) -> dict:
    lx, hy, depth, kind, thick = CANDIDATES[name]
    cfg = copy.deepcopy(load_toml(ROOT / "configs" / "paper" / "mfs_benchmark.toml"))
    cfg["domain"].update(length_x=lx, width_y=2 * hy, depth=depth)
    cfg["layers"][0]["bottom"] = depth
    cfg["absorbing"].update(kind=kind, thickness=thick)
    return cfg


def frf_of_record(u_z: np.ndarray, force: np.ndarray, dt: float, freqs: np.ndarray,
                  n: int | None = None) -> np.ndarray:
    """(P, n_f) H from (P, n_t) u_z and the full (n_t,) force, first n samples."""
    n = n or u_z.shape[1]
    return spectrum(u_z[:, :n].T, dt, freqs) / spectrum(force[:n], dt, freqs)[None]


def run_candidate(cfg: dict, freqs: np.ndarray) -> dict:
    import jax

    from vtts_jax.calibrate.model import FRFModel

    t0 = time.perf_counter()
    m = FRFModel(cfg, [], freqs)
    setup = time.perf_counter() - t0
    res = m.solver.run(m.n_steps, progress=False)
    uz = res.displacement[:, :, 2]
    jax.clear_caches()
    return dict(uz=uz, force=m.force, dt=m.dt, n_elements=m.mesh.n_elements,
                wall_s=res.wall_time, setup_s=setup, n_steps=m.n_steps)


def compare(h: np.ndarray, ref: np.ndarray) -> dict:
    rel = np.abs(h - ref) / np.abs(ref)
    db = 20 * np.log10(np.abs(h) / np.abs(ref))
    return dict(max_rel_complex=rel.max(axis=1).tolist(), max_abs_db=np.abs(db).max(axis=1)
                .tolist(), rel_complex_per_f=rel.tolist())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", help="receivers.npz of the full-size run")
    ap.add_argument("--reuse", action="store_true",
                    help="take the candidates' FRFs from --out (compare only)")
    ap.add_argument("--candidates", nargs="*", default=list(CANDIDATES))
    ap.add_argument("--durations", nargs="*", type=float, default=[0.5, 0.7, 1.0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                          "calibration_size.json"))
    args = ap.parse_args()
    data = read_frf_csv(DATA)
    band = (data.freqs >= 5) & (data.freqs <= 40)
    freqs = data.freqs[band]
    old = json.loads(Path(args.out).read_text()) if args.reuse else {}
    out = {"freqs_hz": freqs.tolist(), "candidates": old.get("candidates", {})}
    ref = None
    if args.full:
        full = np.load(args.full)
        names = [str(s) for s in full["names"]]
        uz_full = full["displacement"][:, :, 2]
        f_full = full["load"] * 4.0  # quarter model: the full force
        dt_full = float(full["dt"])
        steps = int(full["steps_done"])
        uz_full = uz_full[:, :steps]
        # the reference at each record length it has (a partial record of a run still going
        # is the same model's first steps)
        ref = {}
        for d in args.durations:
            n = int(np.floor(d / dt_full + 1e-9)) + 1
            if n <= steps:
                ref[f"{d:g}s"] = frf_of_record(uz_full, f_full, dt_full, freqs, n)
        longest = max(ref, key=lambda k: float(k[:-1]))
        out["points"] = names
        out["reference"] = {
            "config": "configs/paper/mfs_benchmark.toml (quarter of 100 x 100 x 70 m, PML)",
            "dt": dt_full, "steps_done": steps, "record_s": steps * dt_full,
            "frf": {k: {"re": v.real.tolist(), "im": v.imag.tolist()} for k, v in ref.items()}}
        # the reference's own record length: shorter records against its longest
        out["reference_record_vs_longest"] = {k: compare(v, ref[longest]) for k, v in
                                              ref.items()}
        dat = data.h[[data.points.index(n) for n in names]][:, band]
        out["reference_vs_data"] = {k: compare(v, dat) for k, v in ref.items()}
    for name in args.candidates:
        if not args.reuse:
            r = run_candidate(candidate_config(name), freqs)
            entry = dict(box=CANDIDATES[name], n_elements=r["n_elements"], dt=r["dt"],
                         wall_s=r["wall_s"], setup_s=r["setup_s"], frf={})
            for d in args.durations:
                n = int(np.floor(d / r["dt"] + 1e-9)) + 1
                if n <= r["uz"].shape[1]:
                    h = frf_of_record(r["uz"], r["force"], r["dt"], freqs, n)
                    entry["frf"][f"{d:g}s"] = {"re": h.real.tolist(), "im": h.imag.tolist()}
            out["candidates"][name] = entry
        entry = out["candidates"][name]
        if ref is not None:
            entry["vs_full"] = {
                d: compare(np.array(v["re"]) + 1j * np.array(v["im"]), ref[d])
                for d, v in entry["frf"].items() if d in ref}
        print(name, entry["n_elements"], round(entry["wall_s"], 1), "s",
              {d: v["max_rel_complex"] for d, v in entry.get("vs_full", {}).items()}, flush=True)
        write_json(args.out, out)
    write_json(args.out, out)


if __name__ == "__main__":
    main()
