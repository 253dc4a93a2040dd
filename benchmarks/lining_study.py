"""How many elements through the 0.3 m lining? Stable step and surface response of the paper's case.

Two parts (docs/verification_lining.md):

* ``--stable-dt``: what sets the explicit step of configs/paper/h13.toml (the full 100 x 100 x 70 m
  model) for lining_elements = 1 and 2: the damped step as ``SoilSolver`` computes it,
  the undamped element bound, the governing quads (material, edges, angles, aspect ratio) and how
  many quads lie within 1.5x / 2x of the limit, per material.
* default: the paper's case reduced as in tests/soil/test_soil_explicit_convergence.py (Table 3
  layers truncated at 30 m, tunnel at H = 13 m, 30 m long, 40 m wide half model, 30 m deep,
  default absorbing layer, Rayleigh xi = 0.02 at 5/40 Hz, vertical Ricker force f0 = 10 Hz,
  5 kN on the half model, on the track at mid-length), run with lining_elements = 1, 2, 3 on the
  same soil mesh: a_z at point A (surface above the tunnel) and 10 m off over 0.3 s, relative L2
  differences between the lining counts.

    python benchmarks/lining_study.py               # response study (about 2-3 min here)
    python benchmarks/lining_study.py --stable-dt   # h13 stable-step analysis (about 1 min)

Both write JSON to benchmarks/results/ (lining_study.json, lining_study_stable_dt.json).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAYERS = [(0.0, 8.0, "soil_0_8m"), (8.0, 12.0, "soil_8_12m"), (12.0, 16.0, "soil_12_16m"),
          (16.0, 30.0, "soil_16_36m")]
DURATION = 0.3  # [s]


def reduced_case(h: float, n_lining: int):
    """The reduced paper case with ``n_lining`` lining elements: (result, mesh, solver)."""
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    cfg = {
        "domain": {"kind": "tunnel", "length_x": 30.0, "width_y": 40.0, "depth": 30.0,
                   "half_model": True},
        "mesh": {"element_size": h, "fmax_hz": 25.0, "lining_elements": n_lining},
        "tunnel": {"centre_depth": 13.0},
        "layers": [{"top": a, "bottom": b, "material": m} for a, b, m in LAYERS],
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, mat, _ = build_mesh(parse_geometry(cfg))
    track_z = float(mesh.section_nodes[mesh.node_sets["track"], 1].max())
    rec = np.array([[15.0, 0.0, 0.0], [15.0, 10.0, 0.0]])  # A above the tunnel, and 10 m off
    load = PointLoad(mesh, (15.0, 0.0, track_z), "z", Ricker(-5e3, 10.0))
    solver = SoilSolver(mesh, mat, loads=load, receivers=rec)
    res = solver.run(solver.n_steps_for(DURATION), progress=False)
    return res, mesh, solver


def response_study(h: float, counts: list[int]) -> dict:
    t = np.linspace(0.0, DURATION, 601)
    runs = {}
    soil_sections = {}
    for n in counts:
        t0 = time.perf_counter()
        res, mesh, solver = reduced_case(h, n)
        a = np.stack([np.interp(t, res.t, res.acceleration[i, :, 2]) for i in range(2)])
        lin = mesh.section_material == mesh.material_names.index("lining")
        soil_sections[n] = (mesh.section_nodes[np.unique(mesh.section_quads[~lin])],
                            mesh.section_quads.shape[0] - int(lin.sum()))
        runs[n] = dict(a=a, dt=float(res.dt), dt_stable=float(solver.dt_stable),
                       dt_undamped=float(solver.dt_undamped), elements=int(mesh.n_elements),
                       steps=int(len(res.t) - 1), wall_s=time.perf_counter() - t0,
                       peak_a=[float(np.abs(a[i]).max()) for i in range(2)])
        print(f"lining_elements = {n}: dt {res.dt:.4e} s (stable {solver.dt_stable:.4e}, "
              f"undamped {solver.dt_undamped:.4e}), {mesh.n_elements} elements, "
              f"{runs[n]['steps']} steps, {runs[n]['wall_s']:.0f} s, peak a_z at A "
              f"{runs[n]['peak_a'][0]:.4e}, at 10 m {runs[n]['peak_a'][1]:.4e} m/s^2", flush=True)
    # the soil (and base) mesh is the same for every lining count: only the lining changes
    ref_nodes, ref_nq = soil_sections[counts[0]]
    same_soil = all(np.array_equal(v[0], ref_nodes) and v[1] == ref_nq
                    for v in soil_sections.values())

    def rel_l2(x, y):
        return [float(np.linalg.norm(x[i] - y[i]) / np.linalg.norm(y[i])) for i in range(2)]

    ref = max(counts)
    pairs = {f"{a}_vs_{b}": rel_l2(runs[a]["a"], runs[b]["a"])
             for a in counts for b in counts if a < b}
    out = dict(h=h, duration=DURATION, receivers={"A": [15.0, 0.0, 0.0], "10m": [15.0, 10.0, 0.0]},
               same_soil_mesh=bool(same_soil), reference=ref, rel_l2_a_z=pairs,
               runs={str(n): {k: v for k, v in r.items() if k != "a"} for n, r in runs.items()})
    for key, v in pairs.items():
        print(f"relative L2 of a_z, {key}: A {v[0]:.2e}, 10 m {v[1]:.2e}")
    print("same soil mesh for all lining counts:", same_soil)
    return out


def _quad_info(mesh, q, d, p, edges, ang) -> dict:
    return dict(quad=int(q), material=mesh.material_names[mesh.section_material[q]],
                dt=float(d[q]), centre_yz=p[q].mean(0).round(3).tolist(),
                edges=edges[q].round(3).tolist(), angles_deg=ang[q].round(1).tolist(),
                aspect=float(edges[q].max() / edges[q].min()), smallest_edge=float(edges[q].min()))


def stable_dt_study(counts: list[int]) -> dict:
    from paper_hex8 import load_config

    from vtts_jax.soil.fem.materials import rayleigh_coefficients
    from vtts_jax.soil.fem.operator import element_omega_max
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import GEOMETRY_TABLES, parse_geometry
    from vtts_jax.soil.mesh.quad import corner_angles, edge_lengths
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = load_config("configs/paper/h13.toml")  # the paper's hex8 mesh
    out = {}
    for n in counts:
        geo = {k: v for k, v in cfg.items() if k in GEOMETRY_TABLES + ("absorbing",)}
        geo["mesh"] = {**geo["mesh"], "lining_elements": n}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh, mat, _ = build_mesh(parse_geometry(geo))
        t0 = time.perf_counter()
        s = SoilSolver(mesh, mat)
        setup = time.perf_counter() - t0
        # the set-up's first pass: every beta per element, the PML's beta unbounded
        first = s.system(mat, per_element_beta=True, keep=1.0, uncapped=True)
        ke = np.asarray(first.ke, np.float64)
        mass = np.asarray(s.arrays.mass, np.float64)
        rho_q = np.asarray(mat.density, np.float64)[mesh.section_material]
        dt_e = 2.0 / element_omega_max(mesh, ke, mass, rho_q)
        # each quad's own damped limit at the solver's step: dt <= 2 / omega(K', M') there
        _, beta_m = rayleigh_coefficients(np.asarray(mat.damping_ratio), *s.rayleigh_hz)
        beta_q = np.asarray(beta_m)[mesh.section_material] * s.beta_keep
        dt = s.dt_stable  # the diagonal damping is centred in the step: only beta K enters
        dt_d = 2.0 / element_omega_max(mesh, ke * (1 + 2 * beta_q / dt)[:, None, None],
                                       mass, rho_q)
        p = mesh.section_nodes[mesh.section_quads]
        edges, ang = edge_lengths(p), corner_angles(p)
        names = mesh.material_names

        row = dict(elements=int(mesh.n_elements), section_quads=int(mesh.n_section_quads),
                   dt_stable=float(s.dt_stable), dt_undamped=float(s.dt_undamped),
                   dt_auto=float(s.dt), steps_per_second=float(1.0 / s.dt), setup_s=setup)
        for label, d in (("undamped", dt_e), ("damped", dt_d)):
            order = np.argsort(d)
            row[f"governing_{label}"] = [_quad_info(mesh, q, d, p, edges, ang)
                                          for q in order[:4]]
            for f in (1.5, 2.0):
                sel = d < f * d.min()
                u, c = np.unique(mesh.section_material[sel], return_counts=True)
                row[f"within_{f}x_{label}"] = {names[a]: int(b) for a, b in zip(u, c, strict=True)}
            row[f"min_per_material_{label}"] = {
                names[m]: float(d[mesh.section_material == m].min())
                for m in np.unique(mesh.section_material)}
        out[str(n)] = row
        print(f"h13, lining_elements = {n}: {row['elements']} elements, dt stable (damped) "
              f"{row['dt_stable']:.4e} s, undamped {row['dt_undamped']:.4e} s, auto (0.9x) "
              f"{row['dt_auto']:.4e} s = {row['steps_per_second']:.0f} steps per simulated s")
        for label in ("undamped", "damped"):
            g = row[f"governing_{label}"][0]
            print(f"  {label}: governed by {g['material']} quad at {g['centre_yz']}, edges "
                  f"{g['edges']}, angles {g['angles_deg']}; within 1.5x: "
                  f"{row[f'within_1.5x_{label}']}, within 2x: {row[f'within_2.0x_{label}']}")
            print(f"  {label} min per material: "
                  + ", ".join(f"{k} {v:.3e}" for k, v in row[f"min_per_material_{label}"].items()))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stable-dt", action="store_true", help="h13 stable-step analysis")
    ap.add_argument("--h", type=float, default=1.0, help="element size of the response study")
    ap.add_argument("--lining", type=int, nargs="+", default=None, help="lining counts")
    ap.add_argument("--out", default=None, help="JSON path")
    args = ap.parse_args(argv)
    results = ROOT / "benchmarks" / "results"
    results.mkdir(parents=True, exist_ok=True)
    if args.stable_dt:
        data = stable_dt_study(args.lining or [1, 2])
        path = Path(args.out or results / "lining_study_stable_dt.json")
    else:
        data = response_study(args.h, args.lining or [1, 2, 3])
        path = Path(args.out or results / "lining_study.json")
    path.write_text(json.dumps(data, indent=1))
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
