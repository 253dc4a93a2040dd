"""Explicit local time stepping (leap-frog LTS of Diaz & Grote 2009) for the extruded soil model.

The thin, stiff concrete (lining, base) and the few small soil elements next to it limit the
single-rate central-difference step; most of the mesh would allow ~10x more. The elements whose
own stable step is below the coarse step Δt form the *fine* level; their nodes are the fine dofs
(projector P). One coarse step of the scheme (derivation: docs/soil_lts.md) is the single-rate
step with the acceleration ``a = M^-1 r(t_n)`` (every force of the step: loads, stiffness with
its lagged Rayleigh beta term, the PML's element and memory forces) replaced by the filtered

    G(a) = 2 δ_p / Δt²,   δ_0 = 0,  δ_1 = τ² a / 2,
    δ_{m+1} = 2 δ_m - δ_{m-1} + τ² (a - A' P δ_m),   m = 1 .. p-1,   τ = Δt / p,

which for the undamped system is exactly the LTS-LF scheme of Diaz & Grote (the held coarse
force ``w = A (I - P) u_n - f`` and the fine substeps ``z_{m/p} = u_n + δ_m``), written as a
linear map of the step's force so that every other part of the step (the centred diagonal
damping, the PML's averaged diagonal terms, the recording) is unchanged. ``A' = M^-1 K'`` with
``K' = sum_e (1 + 2 β_e / Δt) K_e``: the substeps run on the stiffness that sets the damped
stable step, so a mode of the filtered system meets the Jury condition of the lagged β K term
(docs/soil_lts.md, "Rayleigh β K"). Writing ``δ_m = m² τ² a / 2 + ε_m``, ε is non-zero only on
the *halo*, the nodes of the elements that touch a fine node, so the p - 1 substeps cost one
small operator product each on that sub-mesh; everywhere else G(a) = a.

Levels are found from the element stable-step bound (:func:`choose_levels`), never by the user.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.mesh.types import ExtrudedMesh

#: Most substeps per coarse step considered by :func:`choose_levels`.
MAX_SUBSTEPS = 32
#: Cost of one halo element in a substep relative to one element of the full step, an estimate
#: (the halo uses the dense per-element product, the bulk the 4x cheaper box stencil).
HALO_ELEMENT_COST = 2.0
#: Predicted speed-up below which :func:`choose_levels` keeps the single-rate scheme: the cost
#: model's prediction was 0.7-1.2x the measured gain (docs/soil_lts.md, "Where it is the
#: default"), so a smaller prediction does not promise a faster run.
MIN_GAIN = 1.5


#: The smallest CFL factor the stabilised substep polynomial allows: its bound
#: ``T_p(delta) = 1 / (2 cfl^2 - 1)`` must exceed 1, i.e. cfl > 1/sqrt(2).
MIN_CFL = 1.0 / math.sqrt(2.0)


def chebyshev_parameters(p: int, cfl: float) -> tuple[float, float, float]:
    """(δ, β_ν, κ) of the stabilised substep polynomial for p substeps (docs/soil_lts.md).

    The filtered operator of a fine mode with ``x = Δt² λ`` is
    ``x_eff = 2 (1 - T_p(δ - x / ω) / T_p(δ))`` (T_p Chebyshev, ``ω = 2 T_p'(δ) / T_p(δ)`` so
    that x_eff = x + O(x²)). ``T_p(δ) = 1 / (2 cfl² - 1)`` bounds ``x_eff <= 4 cfl²``, the
    single-rate scheme's margin; δ = 1 (cfl = 1) is the plain LTS-LF, whose fine modes reach
    x_eff = 4 and whose noise runs grow. Returns δ, ``β_ν = p² / ω`` (the substep recursion's
    coefficient) and κ: the substeps are stable for ``τ² λ <= 4 κ`` (argument >= -1).
    """
    if not MIN_CFL < cfl <= 1.0:
        raise ValueError(f"the stabilised LTS polynomial needs a CFL factor in "
                         f"({MIN_CFL:.4f}, 1], got {cfl!r}")
    target = 1.0 / (2.0 * cfl * cfl - 1.0)
    theta = math.acosh(target) / p
    if theta == 0.0:
        return 1.0, 0.5, 1.0
    delta = math.cosh(theta)
    dtp = p * math.sinh(p * theta) / math.sinh(theta)  # T_p'(δ) = p U_{p-1}(δ)
    omega = 2.0 * dtp / target
    return delta, p * p / omega, (1.0 + delta) * omega / (4.0 * p * p)


def quad_stable_steps(omega_q: np.ndarray, beta_q: np.ndarray, substeps: float = 1.0) -> np.ndarray:
    """(nq,) largest coarse step Δt [s] at which each quad is stable when stepped at Δt/substeps.

    Undamped, a quad with highest frequency omega (element bound) needs ``omega Δt / s <= 2``;
    with the lagged ``β K`` term the substeps run on ``(1 + 2 β / Δt) K``, so
    ``(Δt / s)^2 omega^2 (1 + 2 β / Δt) <= 4``, i.e. ``Δt <= -β + sqrt(β² + 4 s² / omega²)``.
    ``substeps = 1`` is the single-rate damped bound of ``explicit.damped_stable_time_step``;
    for the stabilised substeps pass ``p sqrt(κ)`` (:func:`chebyshev_parameters`).
    """
    w = np.asarray(omega_q, dtype=np.float64)
    b = np.broadcast_to(np.asarray(beta_q, dtype=np.float64), w.shape)
    return -b + np.sqrt(b * b + 4.0 * substeps**2 / (w * w))


@dataclass(frozen=True)
class LTSLevels:
    """Two levels of the extruded mesh: the coarse step ``dt`` and ``p`` substeps on the fine one.

    Attributes:
        dt: coarse time step [s] (the step of the whole model).
        p: substeps of the fine level per coarse step (substep dt / p).
        fine_quads: (nf,) section quads (all their x-slabs) stepped at dt / p.
        halo_quads: (nh,) section quads touching a fine node (the fine ones included): the
            elements of the substeps' operator.
        n_section_quads, n_x_elements: mesh size (for the counts).
        dt_single: the single-rate step [s] the split is compared with (at the same CFL factor
            for an automatic step, the stable one for a given step).
        predicted_gain: the cost model's speed-up over single rate at the same CFL factor.
    """

    dt: float
    p: int
    fine_quads: np.ndarray
    halo_quads: np.ndarray
    n_section_quads: int
    n_x_elements: int
    dt_single: float
    predicted_gain: float

    def resolved(self) -> dict[str, Any]:
        """What ``config.resolved.json`` lists: the levels, element counts, steps, substeps."""
        nx = self.n_x_elements
        return {
            "scheme": "lts",
            "levels": [
                {"name": "coarse", "dt": self.dt, "substeps": 1,
                 "elements": (self.n_section_quads - len(self.fine_quads)) * nx},
                {"name": "fine", "dt": self.dt / self.p, "substeps": self.p,
                 "elements": len(self.fine_quads) * nx},
            ],
            "halo_elements": len(self.halo_quads) * nx,
            "dt_single_rate": self.dt_single,
            "predicted_speedup": self.predicted_gain,
        }


def _halo(mesh: ExtrudedMesh, fine: np.ndarray) -> np.ndarray:
    quads = np.asarray(mesh.section_quads)
    fine_nodes = np.unique(quads[fine])
    return np.flatnonzero(np.isin(quads, fine_nodes).any(axis=1))


def levels_for_dt(
    mesh: ExtrudedMesh, omega_q: np.ndarray, beta_q: np.ndarray, dt: float, dt_single: float,
    cfl: float = 0.9, coarse_margin: float = 1.0, max_substeps: int = MAX_SUBSTEPS,
) -> LTSLevels | None:
    """The levels for a given coarse step ``dt`` [s]: the quads not stable at dt (with
    ``coarse_margin`` on their single-rate bound) are fine, with the fewest substeps p that make
    each of them stable under the stabilised polynomial of ``cfl``. None if more than
    ``max_substeps`` would be needed. ``dt_single``: the single-rate step it is compared with."""
    fine = np.flatnonzero(coarse_margin * quad_stable_steps(omega_q, beta_q) < dt)
    p = 1
    if fine.size:
        w = np.asarray(omega_q, np.float64)[fine]
        b = np.broadcast_to(np.asarray(beta_q, np.float64), np.shape(omega_q))[fine]
        for p in range(2, max_substeps + 1):
            kappa = chebyshev_parameters(p, cfl)[2]
            if np.all(quad_stable_steps(w, b, p * math.sqrt(kappa)) >= dt):
                break
        else:
            return None
    halo = _halo(mesh, fine) if fine.size else np.zeros(0, np.int64)
    nq = mesh.n_section_quads
    cost = (nq + (p - 1) * HALO_ELEMENT_COST * halo.size) / dt
    gain = (nq / dt_single) / cost
    return LTSLevels(float(dt), p, fine, halo, nq, mesh.n_x_elements, float(dt_single), gain)


def choose_levels(
    mesh: ExtrudedMesh, omega_q: np.ndarray, beta_q: np.ndarray, cfl: float, dt_single: float,
    max_substeps: int = MAX_SUBSTEPS, min_gain: float = MIN_GAIN,
) -> LTSLevels | None:
    """The two-level split with the lowest predicted cost per simulated second, or None when
    no split beats the single-rate step ``dt_single`` (at the same ``cfl``) by ``min_gain``.

    For p substeps the coarse step is ``min_q max(cfl Δt_q(1), Δt_q(p sqrt κ_p))``
    (:func:`quad_stable_steps`: each quad is either coarse, with the CFL margin, or fine, with
    the margin of the stabilised polynomial), and the cost of a coarse step is the whole mesh
    once plus the halo p - 1 times (weighted by :data:`HALO_ELEMENT_COST`).
    """
    best = None
    one = cfl * quad_stable_steps(omega_q, beta_q, 1)
    for p in range(2, max_substeps + 1):
        kappa = chebyshev_parameters(p, cfl)[2]
        dt_max = float(np.min(np.maximum(one, quad_stable_steps(omega_q, beta_q,
                                                                 p * math.sqrt(kappa)))))
        lv = levels_for_dt(mesh, omega_q, beta_q, dt_max, dt_single, cfl, cfl, max_substeps)
        if lv is None or lv.p == 1:
            continue
        if best is None or lv.predicted_gain > best.predicted_gain:
            best = lv
    if best is None or best.predicted_gain < min_gain:
        return None
    return best


class LTSFilter:
    """The filter G of the module docstring for fixed levels (static setup, jit-able apply).

    Args:
        mesh: the extruded mesh.
        levels: the :class:`LTSLevels`.
        beta_q: (nq,) β [s] per section quad that the stable step accounts for (Rayleigh and
            the PML's stabilising β): the substeps' stiffness is ``(1 + 2 β / Δt) K_e``.
        dtype: compute dtype.
    """

    def __init__(
        self, mesh: ExtrudedMesh, levels: LTSLevels, beta_q: np.ndarray, dtype, cfl: float = 0.9
    ):
        self.levels = levels
        halo = np.asarray(levels.halo_quads)
        nodes, self._force, fine_nodes = self._halo_operator(mesh, halo,
                                                             np.asarray(levels.fine_quads),
                                                             dtype)
        self._nodes = jnp.asarray(nodes, jnp.int32)
        self._halo = jnp.asarray(halo, jnp.int32)
        self._p_mask = jnp.asarray(np.isin(nodes, fine_nodes), dtype)[None, :, None]
        beta = np.broadcast_to(np.asarray(beta_q, np.float64), (mesh.n_section_quads,))[halo]
        self._k_scale = jnp.asarray(1.0 + 2.0 * beta / levels.dt, dtype)
        self.dtype = dtype
        # the scalar part of the recursion (docs/soil_lts.md): r_m = rho_m a + eps_m
        p = levels.p
        delta, beta_nu, _ = chebyshev_parameters(p, cfl)
        rho, c = [0.0, beta_nu], [1.0, delta]
        for m in range(1, p):
            rho.append(2.0 * delta * rho[m] - rho[m - 1] + 2.0 * beta_nu * c[m])
            c.append(2.0 * delta * c[m] - c[m - 1])
        norm = 2.0 / (p * p * c[p])
        if abs(norm * rho[p] - 1.0) > 1e-9:
            raise AssertionError(f"LTS polynomial not consistent: {norm * rho[p]!r}")
        self.delta, self.beta_nu, self.norm = delta, beta_nu, norm
        self._rho = np.asarray(rho[1:p])  # rho_m for m = 1 .. p-1

    def __call__(self, a: jax.Array, ke: jax.Array, inv_mass: jax.Array) -> jax.Array:
        """G(a) for the acceleration a (3, n2, nxn) [m/s²]; ke (nq, 24, 24) [N/m] and inv_mass
        (3, n2, nxn) [1/kg] of the step's system (differentiable in all three)."""
        p = self.levels.p
        if p == 1:
            return a
        dtype = a.dtype
        dt = self.levels.dt
        # 2 beta_nu B x with B = tau^2 M^-1 K' P
        coef = jnp.asarray(2.0 * self.beta_nu * (dt / p) ** 2, dtype)
        two_delta = jnp.asarray(2.0 * self.delta, dtype)
        a_s = a[:, self._nodes, :]
        im_s = coef * inv_mass[:, self._nodes, :]
        k_s = self._halo_ke(ke)
        pm = self._p_mask.astype(dtype)

        def body(carry, rho_m):
            e_prev, e = carry
            e_new = two_delta * e - e_prev - im_s * self._force(pm * (rho_m * a_s + e), k_s)
            return (e, e_new), None

        zero = jnp.zeros_like(a_s)
        (_, eps), _ = jax.lax.scan(body, (zero, zero), jnp.asarray(self._rho, dtype))
        return a.at[:, self._nodes, :].add(jnp.asarray(self.norm, dtype) * eps)

    def _halo_operator(self, mesh: ExtrudedMesh, halo: np.ndarray, fine: np.ndarray, dtype):
        """(section nodes of the halo (sorted), the halo sub-mesh's ``K u``, the fine level's
        section nodes): the hex8 operator of the halo's quads."""
        from vtts_jax.soil.fem.operator import make_internal_force

        quads = np.asarray(mesh.section_quads)
        nodes, inverse = np.unique(quads[halo], return_inverse=True)
        sub = ExtrudedMesh(
            section_nodes=mesh.section_nodes[nodes],
            section_quads=inverse.reshape(-1, 4),
            section_material=np.asarray(mesh.section_material)[halo],
            x_nodes=mesh.x_nodes,
            material_names=mesh.material_names,
        )
        self.sub_mesh = sub
        return nodes, make_internal_force(sub, dtype=dtype, layout="naive"), np.unique(quads[fine])

    def _halo_ke(self, ke):
        """The halo's element stiffness with the substeps' factor ``1 + 2 beta / dt``."""
        return ke[self._halo] * self._k_scale.astype(ke.dtype)[:, None, None]
