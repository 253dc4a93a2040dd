"""What the unstretched concrete costs (docs/soil_lts.md, "What the unstretched concrete
costs"): on the benchmark's bare ring (configs/paper/mfs_benchmark.toml, cut to 30 x 25 m
across, a 4 m PML, a half model in x), a 20 Hz Ricker at the invert, surface receivers at
y = 0, 4, 8 m; relative L2 of the receivers' velocity over 0.5 s against a 40 m long
single-rate run (the PML stretches the lining there), for

* 14 m long: single rate (stretched), LTS (the lining unstretched);
* 40 m long: LTS (the lining unstretched);
* 14 m, single rate with the lining's element-side stretching scaled by f = 0.5, 0.25, 0
  (mass side kept), and the spectral radius of the 14 m LTS split with the same scaling.

    python benchmarks/lts_unstretched_cost.py [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "soil"))
DURATION = 0.5


def main(argv=None) -> None:
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np
    from test_soil_lts_geometries import _config, _solver

    from vtts_jax.soil.solver.stability import spectral_radius

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_unstretched_cost.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")

    def cfg(length):
        return _config("ring", True, "pml", length=length)

    def err(a, b):
        out = []
        for k in range(a.velocity.shape[0]):
            bb = np.stack([np.interp(a.t, b.t, b.velocity[k, :, c]) for c in range(3)], axis=1)
            out.append(float(np.linalg.norm(a.velocity[k] - bb) / np.linalg.norm(bb)))
        return out

    def run(s):
        return s.run(s.n_steps_for(DURATION), progress=False)

    ref = run(_solver(cfg(40.0), time_stepping="single"))
    rows = {}
    for name, length, ts in (("14 m single rate (stretched)", 14.0, "single"),
                             ("14 m LTS (unstretched)", 14.0, "lts"),
                             ("40 m LTS (unstretched)", 40.0, "lts")):
        rows[name] = err(run(_solver(cfg(length), time_stepping=ts)), ref)
        print(f"{name:32s} vs 40 m single rate: {np.round(rows[name], 4)}", flush=True)

    # the lining's element-side stretching scaled by f (mass side kept)
    quads = np.flatnonzero(_solver(cfg(14.0), time_stepping="lts",
                                   stability_check="off").pml_unstretched_q)
    lts = _solver(cfg(14.0), time_stepping="lts", lts_stretched_concrete=True,
                  stability_check="off")
    single = _solver(cfg(14.0), time_stepping="single")

    def scaled(s, full, f):
        groups = []
        for g, ga in zip(s.pml.geom.groups, full.boundary.groups, strict=True):
            keep = jnp.asarray(np.where(np.isin(g.quads, quads), f, 1.0), s.dtype)[:, None]
            groups.append(eqx.tree_at(lambda a: a.d, ga, {k: v * keep for k, v in ga.d.items()}))
        return eqx.tree_at(lambda a: a.boundary.groups, full, tuple(groups))

    full_s, full_l = single.arrays, lts.arrays
    scaling = []
    for f in (1.0, 0.5, 0.25, 0.0):
        single.arrays = scaled(single, full_s, f)
        single._compiled = {}
        e = err(run(single), ref)
        est = spectral_radius(lts.problem, scaled(lts, full_l, f), lts.zero_state(),
                              lts.mask, lts.dt)
        scaling.append({"f": f, "single_rate_error": e, "lts_p": lts.lts_levels.p,
                        "lts_spectral_radius": est.spectral_radius})
        print(f"f = {f:4.2f}: 14 m single rate {np.round(e, 4)}; LTS p = {lts.lts_levels.p} "
              f"spectral radius {est.spectral_radius:.5f}", flush=True)
    out = Path(args.out)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"duration_s": DURATION, "receivers_y_m": [0, 4, 8],
                               "errors": rows, "element_side_scaling": scaling}, indent=1))
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
