"""The Section 3 benchmark at order N against the MFS data: FRFs at A and B from a `vtts soil`
run of a copy of configs/paper/mfs_benchmark.toml with ``[mesh] order`` and element size set.

    python benchmarks/sem_mfs_frf.py --order 4 --element-size 3 --duration 0.5 \\
        --stiffness-xi-max 1.0 --out-dir out/mfs_n4

runs the model (unless ``--skip-run`` and the run directory exists), then writes
benchmarks/results/sem_mfs_frf.json: per frequency 5..40 Hz (1 Hz) at A and B the model's H
[m/N], the data's, the amplitude error [dB] and the phase error [deg], and their rms / max.
``--stiffness-xi-max`` is ``solver.stiffness_xi_max`` (the config's default is 0.25; this
script's, 1.0, is what produced the committed JSON): at order N only the structural concrete's
elements whose ``beta omega_max / 2`` exceeds it lose their beta K; the soil keeps its own
whatever the bound (docs/soil_sem.md, "Rayleigh beta K at order N").

``--damping constant_q`` runs ``[solver] damping = "constant_q"`` (the data's xi as constant Q
over ``--q-band`` with the wave speeds the phase velocities at ``--reference-hz``;
docs/soil_attenuation.md): the like-for-like comparison with the data's hysteretic damping,
except that a causal constant-Q body disperses where the hysteretic one does not. The JSON
then also lists that dispersion's phase estimate: the S wave's travel-time change over the
straight path r, ``2 pi f r / Cs (c(f) / c_r - 1)`` [rad] (and the P wave's, with Cp).

    python benchmarks/sem_mfs_frf.py --order 4 --element-size 3 --damping constant_q \
        --reference-hz 14.14 --out-dir out/mfs_n4_cq --json benchmarks/results/sem_mfs_frf_cq.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.calibrate.data import read_frf_csv  # noqa: E402
from vtts_jax.calibrate.frf import spectrum  # noqa: E402
from vtts_jax.calibrate.misfit import error_db, phase_error_deg  # noqa: E402
from vtts_jax.io import write_json  # noqa: E402

DATA = Path("/work/shared/benchmark/mfs_case_frf.csv")
if not DATA.exists():
    DATA = ROOT.parent.parent / "shared" / "benchmark" / "mfs_case_frf.csv"


def _config(args) -> str:
    text = (ROOT / "configs/paper/mfs_benchmark.toml").read_text()
    text = text.replace("element_size = 1.0    # [m] dx < Cs/(6 fmax) = 250/240 = 1.04 m",
                        f"element_size = {args.element_size}\norder = {args.order}")
    text = text.replace("duration = 1.0        # [s]", f"duration = {args.duration}")
    extra = ""
    if args.damping == "constant_q":
        extra = (f'\ndamping = "constant_q"\nconstant_q_f1_hz = {args.q_band[0]}\n'
                 f"constant_q_f2_hz = {args.q_band[1]}\n"
                 f"constant_q_reference_hz = {args.reference_hz}")
    text = text.replace("symmetry_x0 = true",
                        f"symmetry_x0 = true\nstiffness_xi_max = {args.stiffness_xi_max}{extra}")
    assert f"order = {args.order}" in text and "stiffness_xi_max" in text
    return text


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--element-size", type=float, default=3.0)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--stiffness-xi-max", type=float, default=1.0)
    ap.add_argument("--damping", choices=("rayleigh", "constant_q"), default="rayleigh")
    ap.add_argument("--reference-hz", type=float, default=10.0)
    ap.add_argument("--q-band", type=float, nargs=2, default=(1.0, 100.0))
    ap.add_argument("--out-dir", default="out/mfs_sem")
    ap.add_argument("--skip-run", action="store_true")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/sem_mfs_frf.json"))
    args = ap.parse_args(argv)
    out_dir = Path(args.out_dir)
    wall = None
    if not (args.skip_run and (out_dir / "receivers.npz").exists()):
        # the config beside the run folder: `vtts soil` replaces its --out folder as a whole
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        cfg = out_dir.parent / f"{out_dir.name}.toml"
        cfg.write_text(_config(args))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "vtts_jax.cli", "soil", str(cfg), "--out",
                        str(out_dir)], check=True)
        wall = time.perf_counter() - t0
    summary = json.loads((out_dir / "summary.json").read_text())
    rec = np.load(out_dir / "receivers.npz")
    resolved = json.loads((out_dir / "config.resolved.json").read_text())
    names = [str(n) for n in rec["names"]]
    dt = float(rec["dt"]) if "dt" in rec else float(resolved["derived"]["dt"])
    uz = np.asarray(rec["displacement"])[:, :, 2]  # (P, n_t)
    force = 4.0 * np.asarray(rec["load"])  # quarter model: the full force
    freqs = np.arange(5.0, 41.0)
    h = spectrum(uz.T, dt, freqs) / spectrum(force, dt, freqs)[None]
    data = read_frf_csv(DATA)
    # what Rayleigh damping (xi = 0.04 at 5 and 40 Hz) against the data's hysteretic 0.04
    # alone would give: the S wave's attenuation exp(-xi w r / Cs) over the straight path r
    # from the load to the point, with the Rayleigh xi(f) against 0.04 (an estimate: the
    # surface response also carries P and Rayleigh waves and the near field)
    xi, f1, f2 = 0.04, 5.0, 40.0
    xi_r = xi * (f1 * f2 / freqs + freqs) / (f1 + f2)
    depth, cs = 11.7, 250.0
    out = {"config": _config(args), "order": args.order, "element_size_m": args.element_size,
           "damping": args.damping, "reference_hz": args.reference_hz,
           "duration_s": args.duration, "stiffness_xi_max": args.stiffness_xi_max,
           "dt_s": dt, "run_wall_s": wall,
           "summary": {k: summary[k] for k in ("setup_time_s", "compile_time_s", "wall_time_s",
                                               "wall_time_per_step_s",
                                               "million_element_updates_per_s", "mesh")
                       if k in summary},
           "derived": resolved["derived"], "points": {}}
    for p in ("A", "B"):
        k = data.points.index(p)
        want = (np.interp(freqs, data.freqs, data.h[k].real)
                + 1j * np.interp(freqs, data.freqs, data.h[k].imag))
        got = h[names.index(p)]
        db, ph = error_db(got, want), phase_error_deg(got, want)
        r = float(np.hypot(depth, data.y[k]))
        est = 20.0 * np.log10(np.exp((xi - xi_r) * 2.0 * np.pi * freqs * r / cs))
        disp = None
        if args.damping == "constant_q":
            from vtts_jax.soil.fem import attenuation as at

            cq = at.ConstantQ(args.q_band[0], args.q_band[1], 3, args.reference_hz)
            ratio = np.asarray(at.phase_velocity_ratio(at.anelastic_coefficients(xi, cq), cq,
                                                       2 * np.pi * freqs))
            # a faster wave arrives earlier: phase(H) = -w r / c rises by w r / c (c/c_r - 1)
            disp = np.degrees(2.0 * np.pi * freqs * r / cs * (ratio - 1.0))
            disp_p = np.degrees(2.0 * np.pi * freqs * r / 468.0 * (ratio - 1.0))
            est = np.zeros_like(est)  # the damping is the data's
        out["points"][p] = {
            "f_hz": freqs, "h_re": got.real, "h_im": got.imag, "data_re": want.real,
            "data_im": want.imag, "error_db": db, "phase_error_deg": ph,
            "rms_db": float(np.sqrt(np.mean(db**2))), "max_abs_db": float(np.abs(db).max()),
            "rms_phase_deg": float(np.sqrt(np.mean(ph**2))),
            "max_abs_phase_deg": float(np.abs(ph).max()),
            "rayleigh_damping_estimate_db": est,
            "rms_db_less_estimate": float(np.sqrt(np.mean((db - est) ** 2))),
        }
        if disp is not None:
            out["points"][p]["dispersion_phase_estimate_deg"] = disp
            out["points"][p]["dispersion_phase_estimate_p_wave_deg"] = disp_p
            out["points"][p]["max_abs_phase_less_dispersion_deg"] = float(
                np.abs(ph - disp).max())
        print(f"{p}: rms / max {out['points'][p]['rms_db']:.2f} / "
              f"{out['points'][p]['max_abs_db']:.2f} dB, phase rms "
              f"{out['points'][p]['rms_phase_deg']:.1f} deg; every 5 Hz dB "
              + " ".join(f"{x:.1f}" for x in db[::5]) + "; deg "
              + " ".join(f"{x:.0f}" for x in ph[::5]) + "; Rayleigh-damping estimate dB "
              + " ".join(f"{x:.1f}" for x in est[::5])
              + f"; rms less it {out['points'][p]['rms_db_less_estimate']:.2f} dB"
              + ("" if disp is None else "; dispersion phase estimate S / P deg "
                 + " ".join(f"{x:.0f}" for x in disp[::5]) + " / "
                 + " ".join(f"{x:.0f}" for x in disp_p[::5]) + f"; max |phase| "
                 f"{out['points'][p]['max_abs_phase_deg']:.1f}, less it "
                 f"{out['points'][p]['max_abs_phase_less_dispersion_deg']:.1f} deg"), flush=True)
    write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
