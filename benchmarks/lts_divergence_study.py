"""Which term made local time stepping with the PML grow (docs/soil_lts.md, "Why it
diverged"): the spectral radius of the one-step map, with one term changed at a time, on the
benchmark geometry (configs/paper/mfs_benchmark.toml) cut to a 14 x 30 x 25 m quarter box at
the split `auto` takes on the full benchmark (p = 11, 7.75e-4 s), float64.

    python benchmarks/lts_divergence_study.py [--steps 400] [--out FILE.json]

Prints one line per variant and writes benchmarks/results/lts_divergence_study.json.
"""

from __future__ import annotations

import argparse
import json
import tomllib
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DT = 7.7537e-4


def _model(**kw):
    import jax.numpy as jnp

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run, solver_options
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = tomllib.loads((ROOT / "configs/paper/mfs_benchmark.toml").read_text())
    cfg["domain"].update(length_x=14.0, width_y=30.0, depth=25.0)
    cfg["layers"][0]["bottom"] = 25.0
    cfg["time"]["dt"] = DT
    extra = kw.pop("absorbing", {})
    cfg["absorbing"].update(extra)
    for k in ("loads", "receivers"):
        cfg.pop(k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, materials, _ = build_mesh(parse_geometry(cfg))
    opts = {**solver_options(parse_run(cfg)), "stability_check": "off", **kw}
    return SoilSolver(mesh, materials, dtype=jnp.float64, **opts)


def _without_stretching(s, quads):
    """The set-up's arrays with d = 0 in the element terms of ``quads`` (mass side kept)."""
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    groups = []
    for g, ga in zip(s.pml.geom.groups, s.arrays.boundary.groups, strict=True):
        keep = jnp.asarray(~np.isin(g.quads, quads), jnp.float64)[:, None]
        groups.append(eqx.tree_at(lambda a: a.d, ga, {k: v * keep for k, v in ga.d.items()}))
    return eqx.tree_at(lambda a: a.boundary.groups, s.arrays, tuple(groups))


def main(argv=None) -> None:
    import jax
    import numpy as np

    from vtts_jax.soil.solver.stability import spectral_radius

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_divergence_study.json"))
    args = ap.parse_args(argv)
    rows = []
    with jax.enable_x64(True):
        stretched = _model(lts_stretched_concrete=True)
        lining = np.flatnonzero(np.asarray(stretched.mesh.section_material)
                                == list(stretched.mesh.material_names).index("mfs_lining"))
        variants = [
            ("none (concrete stretched)", stretched, None),
            ("no beta bound in the concrete", _model(lts_stretched_concrete=True,
                                                     cap_pml_beta=False), None),
            ("no stabilising beta", _model(lts_stretched_concrete=True,
                                           absorbing={"pml_stiffness_xi": 0.0}), None),
            ("d = 0 in the lining's element terms", stretched,
             _without_stretching(stretched, lining)),
            ("d = 0 in every fine element's element terms", stretched,
             _without_stretching(stretched, stretched.lts_levels.fine_quads)),
            ("the default (concrete unstretched)", _model(), None),
        ]
        for name, s, arrays in variants:
            est = spectral_radius(s.problem, s.arrays if arrays is None else arrays,
                                  s.zero_state(), s.mask, s.dt, steps=args.steps)
            print(f"{name:46s} p = {s.lts_levels.p:2d}  spectral radius "
                  f"{est.spectral_radius:.5f}", flush=True)
            rows.append({"variant": name, "p": s.lts_levels.p, "dt": s.dt,
                         "elements": s.mesh.n_elements, **est.resolved()})
    out = Path(args.out)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"steps": args.steps, "rows": rows}, indent=1))
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
