"""Convergence in the paper's case (its Figs. 4 and 5), reduced to what this CPU affords.

The paper's layers (Table 3) and tunnel (H = 13 m, radii 2.7 / 3.0 m, Table 4), in a 30 m long,
40 m wide (half model), 30 m deep box with the 5 m absorbing layer; a vertical Ricker force
(f0 = 10 Hz) on the track at mid-length; point A on the surface above the tunnel. Element size
1.5 / 1.0 / 0.75 m at the automatic step, and 1.0 m at half that step. Recorded in
docs/soil_solver.md; run with ``pytest -m slow tests/soil/test_soil_explicit_convergence.py -s``.
"""

import numpy as np
import pytest

LAYERS = [(0.0, 8.0, "soil_0_8m"), (8.0, 12.0, "soil_8_12m"), (12.0, 16.0, "soil_12_16m"),
          (16.0, 30.0, "soil_16_36m")]


def paper_case(h, dt_factor=1.0, duration=0.3):
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    cfg = {
        "domain": {"kind": "tunnel", "length_x": 30.0, "width_y": 40.0, "depth": 30.0,
                   "half_model": True},
        "mesh": {"element_size": h, "fmax_hz": 25.0, "lining_elements": 2},
        "tunnel": {"centre_depth": 13.0},
        "layers": [{"top": a, "bottom": b, "material": m} for a, b, m in LAYERS],
    }
    mesh, mat, _ = build_mesh(parse_geometry(cfg))
    track_z = float(mesh.section_nodes[mesh.node_sets["track"], 1].max())
    rec = np.array([[15.0, 0.0, 0.0], [15.0, 10.0, 0.0]])  # A above the tunnel, and 10 m off
    load = PointLoad(mesh, (15.0, 0.0, track_z), "z", Ricker(-5e3, 10.0))
    s = SoilSolver(mesh, mat, loads=load, receivers=rec)
    dt = s.dt * dt_factor
    if dt_factor != 1.0:
        s = SoilSolver(mesh, mat, loads=load, receivers=rec, dt=dt)
    res = s.run(s.n_steps_for(duration), progress=False)
    return res, mesh


def _resample(res, t):
    return np.stack([np.interp(t, res.t, res.acceleration[i, :, 2]) for i in range(2)])


@pytest.mark.slow
def test_paper_case_converges_with_mesh_and_step():
    t = np.linspace(0.0, 0.3, 601)
    runs = {}
    for label, h, f in (("h1.5", 1.5, 1.0), ("h1.0", 1.0, 1.0), ("h1.0 dt/2", 1.0, 0.5),
                        ("h0.75", 0.75, 1.0)):
        res, mesh = paper_case(h, f)
        runs[label] = (_resample(res, t), res.dt, mesh.n_elements, res.wall_time)
    ref = runs["h0.75"][0]
    rows = {}
    for label, (a, dt, n_el, wall) in runs.items():
        err = [float(np.linalg.norm(a[i] - ref[i]) / np.linalg.norm(ref[i])) for i in range(2)]
        rows[label] = dict(dt=dt, elements=n_el, wall_s=wall, peak_a_A=float(np.abs(a[0]).max()),
                           peak_a_10m=float(np.abs(a[1]).max()), l2_vs_h075=err)
        print(label, rows[label])
    dt_err = [float(np.linalg.norm(runs["h1.0"][0][i] - runs["h1.0 dt/2"][0][i])
                    / np.linalg.norm(runs["h1.0 dt/2"][0][i])) for i in range(2)]
    print("h1.0: dt vs dt/2 relative L2 difference at A and 10 m:", dt_err)
    # refinement brings the coarse meshes closer to the finest; the step hardly matters
    assert rows["h1.0"]["l2_vs_h075"][0] < rows["h1.5"]["l2_vs_h075"][0]
    assert max(dt_err) < 0.01
