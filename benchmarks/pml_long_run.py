"""Long-run stability of the opt-in PML on a full model: noise-seeded energy history.

A random initial displacement (1e-6 m in every free dof) seeds every mode, the grid-scale ones
included; the energy (1/2 v^T M v + 1/2 u^T K u) relative to the initial one is printed after
every chunk. A growing layer shows as a rising tail (docs/soil_pml.md, "Long runs"). The config's
``[absorbing]`` table is used with ``kind = "pml"`` forced; other keys (pml_*) are honoured.

    python benchmarks/pml_long_run.py                       # configs/paper/h13.toml, 12,000 steps
    python benchmarks/pml_long_run.py --steps 4000 --config configs/paper/convergence.toml

Writes benchmarks/results/pml_long_run.json after every chunk (atomic), so an interrupted run
keeps what it had measured.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/paper/h13.toml")
    ap.add_argument("--steps", type=int, default=12000)
    ap.add_argument("--chunk", type=int, default=1000, help="steps between energy samples")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/results/pml_long_run.json")
    args = ap.parse_args(argv)

    import jax.numpy as jnp
    import numpy as np
    from paper_hex8 import load_config

    from vtts_jax.io import write_json
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = load_config(args.config)  # the depth configs on the paper's hex8 mesh
    cfg["absorbing"] = {**cfg.get("absorbing", {}), "kind": "pml"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # element-size rule warnings are the mesher's business
        mesh, materials, _ = build_mesh(parse_geometry(cfg, base_dir=Path(args.config).parent))
    spec = parse_run({"absorbing": cfg["absorbing"]})["absorbing"]
    solver = SoilSolver(mesh, materials, absorbing=spec, dtype=jnp.float32)
    out = {
        "config": args.config, "absorbing": spec.__dict__, "dt_s": solver.dt,
        "dt_stable_s": solver.dt_stable, "elements": mesh.n_section_quads * (mesh.n_x_nodes - 1),
        "pml_elements": solver.pml.geom.n_pml_elements, "seed": args.seed, "steps": [],
        "time_s": [], "energy_over_initial": [],
    }
    print(f"{args.config}: dt {solver.dt:.4g} s, {out['elements']} elements "
          f"({out['pml_elements']} in the PML)", flush=True)
    t0 = time.perf_counter()

    def record(n: int, e: float) -> None:
        out["steps"].append(n)
        out["time_s"].append(n * solver.dt)
        out["energy_over_initial"].append(e)
        out["wall_s"] = time.perf_counter() - t0
        write_json(args.out, out)
        print(f"{n} steps ({n * solver.dt:.3f} s): E/E0 = {e:.3e}  [{out['wall_s']:.0f} s]",
              flush=True)

    solver.noise_energy_history(args.steps, args.chunk, args.seed, on_chunk=record)
    e = np.asarray(out["energy_over_initial"])
    out["decays"] = bool(len(e) and np.all(np.isfinite(e)) and e[-1] <= e[len(e) // 2])
    write_json(args.out, out)
    print("decays:", out["decays"], "->", args.out)
    return out


if __name__ == "__main__":
    main()
