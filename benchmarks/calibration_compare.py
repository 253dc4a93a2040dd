"""The uncalibrated model (true parameters, Rayleigh damping) against the benchmark data.

    python benchmarks/calibration_compare.py [--size-json benchmarks/results/calibration_size.json]

Reads the FRFs that benchmarks/calibration_size.py stored (the full 100 x 100 x 70 m quarter
model and the calibration-sized candidates, all at Cs = 250, Cp = 468, rho = 1900, xi = 0.04
with Rayleigh damping at 5 and 40 Hz) and the data (../shared/benchmark/mfs_case_frf.csv).
Writes docs/calibration_uncalibrated.png (|H|, phase and the dB error per frequency at A and B)
and benchmarks/results/calibration_uncalibrated.json (dB error per frequency and point).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.calibrate.data import read_frf_csv  # noqa: E402
from vtts_jax.calibrate.misfit import error_db, phase_error_deg  # noqa: E402
from vtts_jax.io import save_figure, write_json  # noqa: E402
from vtts_jax.soil.fem.materials import rayleigh_coefficients, rayleigh_damping_ratio  # noqa: E402

DATA = Path("/work/shared/benchmark/mfs_case_frf.csv")
if not DATA.exists():
    DATA = ROOT.parent.parent / "shared" / "benchmark" / "mfs_case_frf.csv"


def _h(d):
    return np.array(d["re"]) + 1j * np.array(d["im"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-json", default=str(ROOT / "benchmarks/results/calibration_size.json"))
    ap.add_argument("--candidate", default="q30x30x25_damping")
    ap.add_argument("--record", default="0.5s")
    args = ap.parse_args()
    s = json.loads(Path(args.size_json).read_text())
    freqs = np.array(s["freqs_hz"])
    data = read_frf_csv(DATA)
    band = (data.freqs >= freqs[0]) & (data.freqs <= freqs[-1])
    d = data.h[:, band]
    models = {}
    if "reference" in s:
        rec = max(s["reference"]["frf"], key=lambda k: float(k[:-1]))
        models[f"full 100x100x70 m, PML, {rec}"] = _h(s["reference"]["frf"][rec])
    cand = s["candidates"][args.candidate]
    models[f"{args.candidate}, {args.record}"] = _h(cand["frf"][args.record])
    out = {"freqs_hz": freqs, "points": data.points, "models": {}}
    for name, h in models.items():
        e = error_db(h, d)
        ph = phase_error_deg(h, d)
        out["models"][name] = dict(error_db=e, phase_error_deg=ph,
                                   rms_db=np.sqrt(np.mean(e**2, axis=1)),
                                   max_abs_db=np.abs(e).max(axis=1),
                                   rms_phase_deg=np.sqrt(np.mean(ph**2, axis=1)))
        print(name, "rms dB", np.round(out["models"][name]["rms_db"], 2), "max |dB|",
              np.round(out["models"][name]["max_abs_db"], 2), "rms phase deg",
              np.round(out["models"][name]["rms_phase_deg"], 1))
    a, b = rayleigh_coefficients(0.04, 5.0, 40.0)
    xi = np.asarray(rayleigh_damping_ratio(a, b, freqs))
    out["rayleigh_xi"] = xi
    write_json(ROOT / "benchmarks/results/calibration_uncalibrated.json", out)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    styles = ["r-", "b--", "g-."]
    for j, p in enumerate(data.points):
        axes[0, j].semilogy(freqs, np.abs(d[j]), "k-", lw=2, label="data (2.5D FE, hysteretic)")
        axes[1, j].plot(freqs, np.degrees(np.unwrap(np.angle(d[j]))), "k-", lw=2)
        for (name, h), st in zip(models.items(), styles, strict=False):
            axes[0, j].semilogy(freqs, np.abs(h[j]), st, label=name)
            axes[1, j].plot(freqs, np.degrees(np.unwrap(np.angle(h[j]))), st)
            axes[2, j].plot(freqs, error_db(h[j], d[j]), st, label=name)
        axes[0, j].set_title(f"point {p} (y = {data.y[j]:g} m)")
        axes[0, j].set_ylabel("|H| [m/N]")
        axes[1, j].set_ylabel("phase [deg]")
        axes[2, j].set_ylabel("20 log10 |H_model / H_data| [dB]")
        axes[2, j].set_xlabel("f [Hz]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
        axes[0, j].legend(fontsize=7)
    ax2 = axes[2, 0].twinx()
    ax2.plot(freqs, xi, "m:", label="Rayleigh xi(f)")
    ax2.set_ylabel("Rayleigh xi(f) (0.04 = data's)", color="m")
    fig.suptitle("uncalibrated model (Cs 250, Cp 468, xi 0.04 Rayleigh 5/40 Hz) vs data")
    fig.tight_layout()
    save_figure(fig, ROOT / "docs/calibration_uncalibrated.png", dpi=100)


if __name__ == "__main__":
    main()
