"""The valid-band rule from the benchmark's FRF convergence study: points per S wavelength at
which the 1/3-octave band levels of the surface FRFs stay within 1 dB of the converged
reference at every point to 30 m.

    python benchmarks/valid_band_rule.py     # reads benchmarks/results/sem_frf_convergence.json

For each run of ``sem_frf_convergence.py`` (order N, element size h, Cs = 250 m/s) the level
of each 1/3-octave band (5 to 80 Hz nominal) is the energy ``sum |H|^2`` over the study's 1 Hz
samples inside the band, per receiver; its error against the reference is
``10 log10(E / E_ref)`` [dB]. The run's valid band ends at the upper edge of the last band
below the first one that is off by more than ``--tol-db`` at some receiver (capped at the
study's last sample, 80 Hz, where the band passes to the end); then

    G = N Cs / (h f_valid)      points per shear wavelength.

Writes benchmarks/results/valid_band_rule.json with every run's band errors, its f_valid and
G, and G per order: the largest G over the runs of that order whose band ends below 80 Hz
(the rule binds there), else the smallest over the censored ones (a bound: the study reached
no band that failed). ``soil/mesh/valid_band.py`` holds the rule's values.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.io import write_json  # noqa: E402
from vtts_jax.metrics.bands import third_octave_bands  # noqa: E402

CS = 250.0  # [m/s] the benchmark's soil


def band_errors(f, h, h_ref, bands) -> np.ndarray:
    """(n_b, n_rec) band-level errors [dB] (NaN for a band without samples)."""
    out = np.full((bands["f_lower_hz"].size, h.shape[0]), np.nan)
    for i, (lo, hi) in enumerate(zip(bands["f_lower_hz"], bands["f_upper_hz"], strict=True)):
        sel = (f >= lo) & (f <= hi)
        if sel.any():
            out[i] = 10 * np.log10(np.sum(np.abs(h[:, sel]) ** 2, axis=1)
                                   / np.sum(np.abs(h_ref[:, sel]) ** 2, axis=1))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default=str(ROOT / "benchmarks/results/sem_frf_convergence.json"))
    ap.add_argument("--tol-db", type=float, default=1.0)
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/valid_band_rule.json"))
    args = ap.parse_args(argv)
    d = json.loads(Path(args.study).read_text())
    f = np.asarray(d["f_hz"])
    ref = d["reference"]
    h_ref = np.asarray(ref["h_re"]) + 1j * np.asarray(ref["h_im"])
    bands = third_octave_bands(5.0, 80.0)
    out = {"command": "python benchmarks/valid_band_rule.py " + " ".join(sys.argv[1:]),
           "tol_db": args.tol_db, "cs_m_s": CS, "band_nominal_hz": bands["f_nominal_hz"],
           "runs": {}, "points_per_wavelength": {}}
    per_order: dict[int, list[tuple[float, bool]]] = {}
    for name, r in d["runs"].items():
        h = np.asarray(r["h_re"]) + 1j * np.asarray(r["h_im"])
        err = band_errors(f, h, h_ref, bands)
        worst = np.nanmax(np.abs(err), axis=1)
        bad = np.flatnonzero(worst > args.tol_db)
        censored = bad.size == 0
        if censored:
            f_valid = float(f[-1])
        else:
            f_valid = float(min(bands["f_upper_hz"][bad[0] - 1], f[-1])) if bad[0] > 0 else 0.0
        n, size = int(r["order"]), float(r["element_size_m"])
        g = n * CS / (size * f_valid) if f_valid > 0 else None
        out["runs"][name] = {"order": n, "element_size_m": size, "band_error_db": err,
                             "band_worst_abs_db": worst, "f_valid_hz": f_valid,
                             "censored_at_80_hz": censored, "points_per_wavelength": g}
        if g is not None:
            per_order.setdefault(n, []).append((g, censored))
        print(f"{name}: order {n}, h {size:g} m: worst band error [dB] "
              + " ".join(f"{x:.2f}" for x in worst)
              + f"; valid to {f_valid:.1f} Hz{' (censored)' if censored else ''}; G = "
              + (f"{g:.2f}" if g is not None else "none"), flush=True)
    for n, rows in sorted(per_order.items()):
        bound = [g for g, c in rows if not c]
        out["points_per_wavelength"][str(n)] = {
            "value": max(bound) if bound else min(g for g, _ in rows),
            "censored": not bound}
    print("G per order:", {k: round(v["value"], 2) for k, v in
                           out["points_per_wavelength"].items()})
    write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
