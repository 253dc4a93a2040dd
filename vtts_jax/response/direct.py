"""Direct mode: the fastener forces applied inside the FE time loop (the paper's VDLOAD), the
reference the superposition is tested against and the path nonlinear extensions will need.

The soil model is finite: its monitoring section is the mid plane ``x_c`` of the unabsorbed
region, the track is mapped onto it with ``x_offset = x_c - x_section``, and supports inside
the absorbing layers are dropped (the paper applies its loads only up to the infinite
elements). The step and the recording interval are those of the Green's run (``dt_divides``:
a whole number of steps per track sample), so the two modes' records share their times.
"""

from __future__ import annotations

import numpy as np

from vtts_jax.response.greens import greens_planes
from vtts_jax.response.model import SoilModel
from vtts_jax.response.passage import PassageLayout, PassageRecord, TrackForces


def direct_record(soil: SoilModel, forces: TrackForces, layout: PassageLayout, *,
                  n_steps: int | None = None, progress: bool = True) -> PassageRecord:
    """Receiver histories of the first scenario of ``forces`` by a direct FE run."""
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.train_loads import fastener_loads

    mesh, setup = soil.mesh, soil.setup
    thick = soil.absorbing.thickness if soil.absorbing.enabled else 0.0
    # the Green's runs' load plane (an element boundary): the two modes' models coincide
    x_c = float(mesh.x_nodes[greens_planes(mesh, thick)[0]])
    T = float(forces.t[1] - forces.t[0])
    pts = np.array([[x_c, y, z] for y, z in zip(setup.receiver_y, setup.receiver_z,
                                                 strict=True)])
    float64 = setup.dtype == "float64"
    with jax.enable_x64(float64):
        train = fastener_loads(
            mesh, forces.t, forces.fastener_force[0], forces.support_x,
            x_offset=x_c - layout.x_section, x_margin=thick,
            rail_half_gauge=setup.rail_half_gauge, track_set=setup.track_set,
        )
        solver = SoilSolver(
            mesh, soil.materials_table, loads=train.load, receivers=pts, dt="auto",
            dt_divides=T, record_every=None, record_mean=True, absorbing=setup.absorbing,
            dtype=jnp.float64 if float64 else jnp.float32, chunk_steps=setup.chunk_steps,
            **setup.solver,
        )
        p = solver.record_every
        n = n_steps if n_steps is not None else (forces.t.size - 1) * p + 1
        res = solver.run(n, progress=progress)
    line = {q: np.transpose(getattr(res, q), (0, 2, 1))[None] for q in
            ("displacement", "velocity", "acceleration")}
    return PassageRecord(
        t=res.t, receiver_y=np.asarray(setup.receiver_y), receiver_z=np.asarray(setup.receiver_z),
        line=line, map_x=np.zeros(0), map=None, layout=layout, forces=forces,
        info={"steps": res.steps_done, "dt_soil": solver.dt, "wall_s": res.wall_time,
              "n_supports_loaded": int(train.support_index.size), "x_offset": x_c
              - layout.x_section},
    )
