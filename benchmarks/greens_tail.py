"""How much of a cached Green's-function record is left at its end: the fraction of each
vertical surface trace's energy after a time, and the last 50 ms's largest value over the
trace's peak, for the displacement, velocity and acceleration Green's functions.

    python benchmarks/greens_tail.py ~/.cache/vtts/greens-<key>.npz [--json OUT.json]

The model's energy ratio at the end (``energy_ratio_at_end`` in the file's info) counts the
whole model, lining and absorbing layers included; this counts what the superposition uses.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def tail_figures(path: Path, after_s=(0.1, 0.2, 0.3, 0.4)) -> dict:
    with np.load(path, allow_pickle=True) as z:
        t = z["t"]
        info = json.loads(str(z["info"]))
        out = {"file": str(path), "record_length_s": info["record_length_s"],
               "model_energy_ratio_at_end": info["energy_ratio_at_end"],
               "order": int(z["order"]) if "order" in z.files else 1,
               # [m] the unit load's track level (the paper configs: 1.9 m below the centre)
               "load_point_z_m": (float(np.asarray(z["load_point"]).reshape(-1, 3)[0, 2])
                                  if "load_point" in z.files and z["load_point"].size else None)}
        last = t > t[-1] - 0.05
        for name in ("G", "G_velocity", "G_acceleration"):
            g = z[name][:, :, 2, :]  # vertical component at every offset and receiver
            e = g**2
            ratio = np.abs(g[..., last]).max(axis=-1) / np.abs(g).max(axis=-1)
            # where the late signal's energy is: power spectrum of the record after 0.3 s,
            # summed over every trace
            late = g[..., t > 0.3]
            power = (np.abs(np.fft.rfft(late, axis=-1)) ** 2).reshape(-1, late.shape[-1] // 2 + 1
                                                                       ).sum(axis=0)
            freq = np.fft.rfftfreq(late.shape[-1], float(t[1] - t[0]))
            share_100 = float(power[freq > 100.0].sum() / power.sum())
            out[name] = {
                "energy_fraction_after_s": {f"{a:g}": float(e[..., t > a].sum() / e.sum())
                                            for a in after_s},
                "last_50ms_over_peak_median": float(np.median(ratio)),
                "last_50ms_over_peak_max": float(ratio.max()),
                "after_0.3s_peak_frequency_hz": float(freq[np.argmax(power)]),
                "after_0.3s_power_fraction_above_100hz": share_100}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("greens", type=Path, nargs="+")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    res = [tail_figures(p.expanduser()) for p in args.greens]
    for r in res:
        print(f"{r['file']}: order {r['order']}, record {r['record_length_s']:.3f} s, model "
              f"energy left {r['model_energy_ratio_at_end']:.3g}")
        for name in ("G", "G_velocity", "G_acceleration"):
            d = r[name]
            fr = ", ".join(f"t > {k} s: {v:.2g}" for k, v in d["energy_fraction_after_s"].items())
            print(f"  {name}: energy {fr}; last 50 ms / peak median "
                  f"{d['last_50ms_over_peak_median']:.3g}, max {d['last_50ms_over_peak_max']:.3g}; "
                  f"after 0.3 s: peak at {d['after_0.3s_peak_frequency_hz']:.0f} Hz, "
                  f"{d['after_0.3s_power_fraction_above_100hz']:.2f} of the power above 100 Hz")
    if args.json:
        from vtts_jax.io import write_json

        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
