"""Stability of the discrete PML with its stabilisation (CFS alpha + beta K in the layer,
docs/soil_pml.md "Stability constants"): spectral radius of the one-step map on tiny boxes with
the PML on one face, two faces (an edge) and three faces (a corner); slow: noise-seeded long runs
(a box with nu = 1/3 and 0.37 at two steps, a reduced tunnel model with the paper's layers) whose
energy must decay, and a control that grows.
"""


import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.solver.simulate import SoilSolver

RHO, CP, CS = 1900.0, 500.0, 250.0


def _quarter_box(n: float, size: float = 1.0) -> ExtrudedMesh:
    b = box_mesh(n, n, n, size, y_min=0.0)
    return ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                        b.material_names, symmetric_y0=True, node_sets=b.node_sets)


def _solver(mesh, spec, faces, dt, dtype):
    # only the PML's faces are restricted; the dashpots stay on x_max, y_max, z_min
    mat = MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [0.0])
    return SoilSolver(mesh, mat, absorbing=spec, dt=dt, symmetry_x0=True, dtype=dtype,
                      pml_faces=faces)


def _spectral_radius(s) -> tuple[float, float]:
    """(max |eig|, max |eig| over the oscillating eigenvalues) of the one-step map."""
    flat, unravel = jax.flatten_util.ravel_pytree(s.zero_state())

    def f(x):
        return jax.flatten_util.ravel_pytree(s.step(s.arrays, unravel(x), jnp.asarray(0))[0])[0]

    ev = np.linalg.eigvals(np.asarray(jax.jit(jax.jacfwd(f))(flat)))
    osc = np.abs(np.angle(ev)) > 1e-6
    return float(np.abs(ev).max()), float(np.abs(ev[osc]).max())


# a 2 m layer of 1 m elements with R = 0.246: the same d_0 h / Cp (1.05) as the default 5 m
# layer with R = 3e-2 (d_0 = 3 Cp ln(1/R) / (2 L), R_2 = R_5^(2/5))
SPEC = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246)


# the corner case takes ~25 s (3 faces of memory in the one-step map): slow suite
FACES = [
    ("x_max",),
    ("x_max", "y_max"),
    pytest.param(("x_max", "y_max", "z_min"), marks=pytest.mark.slow, id="corner"),
]


@pytest.mark.parametrize("faces", FACES)
def test_one_step_map_of_the_stabilised_pml_has_no_growing_mode(faces):
    """3 m quarter box, 2 m layer: every eigenvalue of the step map within 1 + 1e-9."""
    with jax.enable_x64(True):
        s = _solver(_quarter_box(3.0), SPEC, faces, 3e-4, jnp.float64)
        assert s.pml is not None and s.absorbing.pml_stiffness_xi > 0
        rho, rho_osc = _spectral_radius(s)
        assert rho <= 1.0 + 1e-9
        assert rho_osc < 1.0 - 1e-5  # every oscillating mode decays


@pytest.mark.slow
@pytest.mark.parametrize("faces", FACES)
def test_the_bare_pml_grows_where_the_stabilised_one_does_not(faces):
    """4 m quarter box, 2 m layer: measured bare growth ~38-41 /s at ~85 Hz (docs/soil_pml.md,
    "Spectral radius of the one-step map")."""
    with jax.enable_x64(True):
        mesh = _quarter_box(4.0)
        assert _spectral_radius(_solver(mesh, SPEC, faces, 3e-4, jnp.float64))[0] \
            <= 1.0 + 1e-9
        bare = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.063,
                             pml_alpha_hz=0.0, pml_stiffness_xi=0.0)
        s0 = _solver(mesh, bare, faces, 3e-4, jnp.float64)
        assert _spectral_radius(s0)[0] > 1.0 + 1e-3


def _noise_energies(s, steps: int, chunk: int, seed: int) -> np.ndarray:
    e = s.noise_energy_history(steps, chunk, seed)
    print(f"energy / initial every {chunk} steps:", [f"{x:.1e}" for x in e])
    return e


def _noise_run(cp, cs, dt, steps, seed=1, spec=None):
    """Quarter box 14 x 14 x 14 m (1 m elements), 5 m PML on x_max, y_max and z_min (a corner),
    noise-seeded (:func:`_noise_energies`), energy every 1000 steps."""
    mesh = _quarter_box(14.0)
    mat = MaterialTable.from_velocities(("soil",), [cp], [cs], [RHO], [0.0])
    s = SoilSolver(mesh, mat, absorbing=spec or AbsorbingSpec(kind="pml"), dt=dt,
                            symmetry_x0=True, dtype=jnp.float32)
    return _noise_energies(s, steps, 1000, seed)


def _decays(e: np.ndarray, n_expected: int) -> bool:
    # the noise leaves through the layer and nothing grows back: an unstable layer grows
    # 1e4-fold or more over the run (docs/soil_pml.md "Long runs")
    return (len(e) == n_expected and bool(np.all(np.isfinite(e))) and e.max() <= 1.0
            and e[-1] <= e[len(e) // 2] and e[-1] <= 0.1 * e[0])


# (Cp, Cs, dt): nu = 1/3 at the soil's own step, nu = 0.37 (Cp/Cs 2.2, the paper's 8-12 m and
# 16-36 m layers) at its own step and at the lining-governed step of the paper's mesh
NOISE_CASES = [(CP, CS, 6e-4), (724.0, 329.0, 4e-4), (724.0, 329.0, 5.5e-5)]


@pytest.mark.slow
@pytest.mark.parametrize(("cp", "cs", "dt"), NOISE_CASES)
def test_energy_of_noise_decays_over_the_run_with_the_5m_pml(cp, cs, dt):
    """The default PML, 16,000-20,000 steps. Measured (30,000 / 20,000-step runs, other seeds):
    nu 1/3, 6e-4 s: 1.9e-2 -> 9.8e-5; nu 0.37, 4e-4 s: 1.9e-2 -> 9.7e-5; 5.5e-5 s: 0.16 ->
    4.6e-3 (docs/soil_pml.md, "Stability of the defaults")."""
    steps = 20000 if dt > 1e-4 else 16000
    assert _decays(_noise_run(cp, cs, dt, steps), steps // 1000)


@pytest.mark.slow
def test_the_earlier_stabilisation_grows_at_poisson_ratio_037():
    """Control: the same run with constant beta (xi_h 0.25) and R = 1e-2 grows ~4 /s at an outer
    edge (what the default's graded beta and weaker R fixed)."""
    old = AbsorbingSpec(kind="pml", pml_reflection=1e-2, pml_stiffness_xi=0.25,
                        pml_stiffness_power=0.0)
    assert not _decays(_noise_run(724.0, 329.0, 4e-4, 10000, seed=9, spec=old), 10)


@pytest.mark.slow
def test_noise_decays_in_a_reduced_tunnel_model_with_the_pml(reduced_tunnel):
    """The paper's layers (nu 0.30-0.37) to 26 m, the tunnel at H = 13 m with its lining and base
    crossing both x-end layers, 14 m long, 28 m wide half model, 1 m elements, the PML on every
    absorbing face, its own (lining-governed) step, 20,000 steps (~1.1 s). With d_0 from the
    concrete's own Cp this grew 1e15-fold in 0.05 s; with too little beta in the concrete
    (PML_STIFF_STEP_FRACTION 0.95 or 1.0) it grows; measured at 0.85: 4.9e-4 -> 3.5e-5 per 2000
    steps (docs/soil_pml.md, "Stiff inclusions")."""
    mesh, mat = reduced_tunnel(14.0)
    # single rate: the PML at the lining-governed step this test is about (local time
    # stepping's own long run is in tests/soil/test_soil_lts.py)
    s = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml"), dtype=jnp.float32,
                   time_stepping="single")
    assert np.isfinite(s.pml_beta_cap).sum() > 0  # the concrete's beta is bounded
    assert _decays(_noise_energies(s, 20000, 2000, seed=1), 10)
