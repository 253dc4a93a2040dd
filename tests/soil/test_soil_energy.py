"""Energy conservation of the undamped explicit scheme (float64, no absorbing layer)."""

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.solver.explicit import State, discrete_energy
from vtts_jax.soil.solver.simulate import SoilSolver


def _energy_history(n_steps, dt_factor=0.9):
    mesh = box_mesh(8.0, 8.0, 6.0, 1.0)
    mat = MaterialTable.from_velocities(
        ("soil",), [500.0], [250.0], [1900.0], [0.0], dtype=jnp.float64
    )
    solver = SoilSolver(
        mesh, mat, absorbing=AbsorbingSpec(enabled=False), dtype=jnp.float64, dt="auto",
        cfl=dt_factor,
    )
    sys = solver.arrays
    xyz = mesh.nodes()
    r2 = ((xyz - [4.0, 0.0, -3.0]) ** 2).sum(axis=1)
    u0 = np.zeros((mesh.n_nodes, 3))
    u0[:, 2] = 1e-3 * np.exp(-r2 / 2.0)
    u0[:, 0] = 5e-4 * np.exp(-r2 / 3.0) * xyz[:, 1]
    state = State(jnp.asarray(mesh.flat_to_field(u0)), jnp.zeros(mesh.field_shape))
    f = solver.internal_force

    @jax.jit
    def run(sys, state):  # sys as an argument: closed-over arrays would be folded as constants
        def body(s, n):
            s_new, _ = solver.step(sys, s, n)
            e = discrete_energy(sys.mass, s.u, s.v, s_new.v, f(s.u, sys.ke))
            v_avg = 0.5 * (s.v + s_new.v)
            e_avg = 0.5 * jnp.sum(sys.mass[None] * v_avg**2) + 0.5 * jnp.sum(s.u * f(s.u, sys.ke))
            return s_new, (e, e_avg)

        return jax.lax.scan(body, state, jnp.arange(n_steps))[1]

    e, e_avg = run(sys, state)
    return np.asarray(e), np.asarray(e_avg), solver


def test_undamped_energy_drift_below_1e_5_over_2000_steps():
    with jax.enable_x64(True):
        e, e_avg, solver = _energy_history(2000)
    assert solver.dt == solver.dt_undamped * 0.9  # no damping: nothing shortens the step
    drift = np.max(np.abs(e - e[0])) / e[0]
    assert drift <= 1e-5, drift
    # the energy with the averaged velocity is not conserved exactly, it oscillates by O(dt^2)
    # (a check that the exact invariant above is not trivially constant)
    osc = np.max(np.abs(e_avg - e[0])) / e[0]
    assert 1e-6 < osc < 0.5, osc
    # and the motion is real: kinetic and strain energy exchange
    assert e[0] > 0
