"""The material-dependent arrays of a soil model: ``assemble(...) -> SystemArrays``.

Pure and differentiable in the material table (what calibration differentiates): element
stiffness per section quad, lumped mass, the diagonal damping (Rayleigh ``alpha M``, the
damping layer's graded damping and the Lysmer dashpots), the Rayleigh ``beta`` per quad (the
fraction ``keep`` of each material's beta that the stiffness-damping policy gives it,
:func:`~vtts_jax.soil.solver.setup.stiffness_damping_policy`) and the PML's arrays
(:func:`~vtts_jax.soil.boundary.pml.pml_arrays`, with the set-up's bound of its stabilising beta
and the quads that cross it unstretched). The set-up's choices are arguments; the
:class:`~vtts_jax.soil.solver.simulate.SoilSolver` holds them and calls this as
``solver.system(materials)``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.fingerprint import value_digest
from vtts_jax.soil.boundary.absorbing import absorbing_damping
from vtts_jax.soil.boundary.pml import PML, pml_arrays
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.operator import lumped_mass, section_stiffness
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.solver.explicit import SystemArrays


def quad_material(mesh: ExtrudedMesh) -> jax.Array:
    """(nq,) material index per section quad, int32 (numpy int64 indices trip JAX's caches
    across ``enable_x64`` contexts)."""
    return jnp.asarray(mesh.section_material, jnp.int32)


def rayleigh_per_quad(mesh: ExtrudedMesh, materials: MaterialTable,
                      rayleigh_hz: tuple[float, float], keep) -> tuple[jax.Array, jax.Array]:
    """(alpha_q [1/s], beta_q [s]) per section quad: the Rayleigh coefficients of its material
    (equal to the damping ratio at the two ``rayleigh_hz``), beta times ``keep`` (0..1)."""
    q = quad_material(mesh)
    alpha, beta = rayleigh_coefficients(materials.damping_ratio, *rayleigh_hz)
    beta_q = jnp.asarray(beta)[q]
    return jnp.asarray(alpha)[q], beta_q * jnp.asarray(keep, beta_q.dtype)


def elastic_moduli(materials: MaterialTable, constant_q, q, dtype):
    """(lam, mu, attenuation): the materials' Lame parameters [Pa] (n_mat,) as the stiffness
    takes them, the config's without constant Q (attenuation None), the unrelaxed ones and
    the elements' :class:`~vtts_jax.soil.fem.attenuation.AttenuationArrays` with it."""
    if constant_q is None:
        lam, mu = materials.lame()
        return lam, mu, None
    from vtts_jax.soil.fem.attenuation import unrelaxed_lame

    return unrelaxed_lame(materials, constant_q, q, dtype)


def pml_system_arrays(mesh: ExtrudedMesh, pml: PML, materials: MaterialTable, dtype,
                      beta_cap: np.ndarray | None = None,
                      unstretched_q: np.ndarray | None = None, constant_q=None) -> dict:
    """The PML's arrays for ``materials``, with the bound ``beta_cap`` [s] per quad of its
    stabilising beta and its unstretched quads (None: neither); with ``constant_q`` on the
    unrelaxed moduli, its correction forces relaxed as the interior's."""
    q = quad_material(mesh)
    lam, mu, att = elastic_moduli(materials, constant_q, q, dtype)
    cp, _ = materials.wave_speeds()
    return pml_arrays(
        mesh, pml.spec, pml.geom, jnp.asarray(lam, dtype)[q], jnp.asarray(mu, dtype)[q],
        jnp.asarray(cp, dtype)[q], jnp.asarray(materials.density, dtype)[q], dtype,
        beta_cap, unstretched_q, y_q=None if att is None else att.y_q,
    )


def assemble(
    mesh: ExtrudedMesh,
    materials: MaterialTable,
    *,
    dtype,
    mask: jax.Array,
    rayleigh_hz: tuple[float, float],
    keep,
    formulation: str,
    per_element_beta: bool = True,
    absorbing: AbsorbingSpec | None = None,
    geom=None,
    pml: PML | None = None,
    pml_beta_cap: np.ndarray | None = None,
    pml_unstretched_q: np.ndarray | None = None,
    constant_q=None,
) -> SystemArrays:
    """Stiffness, mass and damping arrays for ``materials`` (see the module docstring).

    ``per_element_beta`` False: one beta for all (the first quad's; the set-up checked they are
    equal), applied on the internal force of ``u + beta v`` (one operator call, no per-element
    scaling). ``geom``: the absorbing layer's geometry
    (:func:`~vtts_jax.soil.boundary.absorbing.absorbing_geometry`) or None without one.
    ``constant_q`` (a :class:`~vtts_jax.soil.fem.attenuation.ConstantQ`): each material's
    damping ratio as constant Q instead of Rayleigh damping: the stiffness of the unrelaxed
    moduli, ``attenuation`` the quads' anelastic coefficients, no alpha M and no beta K
    (``rayleigh_hz`` and ``keep`` unused).
    """
    q = quad_material(mesh)
    lam, mu, attenuation = elastic_moduli(materials, constant_q, q, dtype)
    cp, cs = materials.wave_speeds()
    rho_q = jnp.asarray(materials.density, dtype)[q]
    lam_q, mu_q = jnp.asarray(lam, dtype)[q], jnp.asarray(mu, dtype)[q]
    alpha_q, beta_q = rayleigh_per_quad(mesh, materials, rayleigh_hz, keep)
    alpha_q, beta_q = alpha_q.astype(dtype), beta_q.astype(dtype)
    if constant_q is not None:  # constant Q replaces Rayleigh's alpha M and beta K
        alpha_q, beta_q = jnp.zeros_like(alpha_q), jnp.zeros_like(beta_q)
    ke = section_stiffness(mesh, lam_q, mu_q, formulation).astype(dtype)
    mass = lumped_mass(mesh, rho_q).astype(dtype)
    damping = jnp.broadcast_to(
        lumped_mass(mesh, rho_q * alpha_q).astype(dtype)[None], mesh.field_shape
    )
    if geom is not None:
        damping = damping + absorbing_damping(
            mesh, absorbing, geom, mass, rho_q, jnp.asarray(cp, dtype)[q],
            jnp.asarray(cs, dtype)[q],
        )
    if per_element_beta:
        beta_per_quad, beta = beta_q, jnp.zeros((), dtype)
    else:
        beta_per_quad, beta = None, beta_q[0]
    inv_mass = mask / mass[None]
    arrays = None if pml is None else pml_system_arrays(
        mesh, pml, materials, dtype, pml_beta_cap, pml_unstretched_q, constant_q)
    return SystemArrays(ke, beta_per_quad, beta, inv_mass, damping * mask, mass, mask, arrays,
                        attenuation)


# The set-up's compiled first-pass assemblies, shared by set-ups with equal inputs (the element
# stiffness with incompatible modes takes seconds to compile; tests and parameter studies build
# many solvers on one mesh). Keyed by the value of every input, so no setting can be missed.
_FIRST_PASS: OrderedDict[str, Callable] = OrderedDict()
_FIRST_PASS_SIZE = 16


def first_pass_assembly(mesh: ExtrudedMesh, *, dtype, mask: jax.Array,
                        rayleigh_hz: tuple[float, float], formulation: str,
                        absorbing: AbsorbingSpec | None, geom, pml: PML | None,
                        constant_q=None) -> Callable[[MaterialTable], SystemArrays]:
    """``f(materials) -> SystemArrays``, jitted: :func:`assemble` with every beta per element
    (keep = 1) and the PML's stabilising beta unbounded, what the set-up's first pass
    (:func:`~vtts_jax.soil.solver.scheme.step_bounds`) measures."""
    inputs = (mesh, jnp.dtype(dtype).name, mask, rayleigh_hz, formulation, absorbing, geom, pml,
              constant_q)
    key = value_digest(inputs)
    hit = _FIRST_PASS.get(key)
    if hit is None:
        hit = jax.jit(lambda m: assemble(
            mesh, m, dtype=dtype, mask=mask, rayleigh_hz=rayleigh_hz, keep=1.0,
            formulation=formulation, per_element_beta=True, absorbing=absorbing, geom=geom,
            pml=pml, constant_q=constant_q))
        _FIRST_PASS[key] = hit
        if len(_FIRST_PASS) > _FIRST_PASS_SIZE:
            _FIRST_PASS.popitem(last=False)
    else:
        _FIRST_PASS.move_to_end(key)
    return hit
