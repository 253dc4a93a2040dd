"""Coupled vehicle-track time stepping: one pure function (model, speed, class, key) -> forces.

The train (``n_cars`` half cars, all wheels on one rail) runs in +x at constant speed over a
rail fixed in space. The rail is long enough to hold the whole train over the whole run plus
``margin`` at both ends (:func:`geometry`), so the rail ends never come near a wheel.

Initial state: static equilibrium at t = 0 (rail deflected under the static wheel loads,
suspensions compressed, contacts carrying P0 including the irregularity under each wheel), zero
velocities. The remaining start-up transient (the load starting to move) is excluded from the
summary statistics by ``settings.stats_start``.

Newmark step: vehicle and rail are advanced with their own constant Khat^-1 (vehicle: dense
10x10 per car; rail: truncated band, :mod:`vtts_jax.track.rail`), and the contact forces of the
step are solved *exactly* with the Schur complement of the coupled step: with the free
(contact-less) predictions u_free and the influence vectors h_j = Hr N_j^T,

    delta(F) = N u_r,free + eta - z_w,free - (N Hr N^T + Gw) F
    linear: (I + Kcr A) F = Kcr (N u_r,free + eta - z_w,free),   A = N Hr N^T + Gw

(a n_wheels x n_wheels system per step; Gw the wheel block of the vehicle's Khat^-1); Hertz:
Newton on F = P(delta(F)) from the linear solution. The coupled step is therefore the
monolithic Newmark step of the whole system, not a staggered one (which would be unstable with
the stiff contact at these time steps).

Zhai step: explicit for everything (lumped rail mass), contact forces from the predicted
displacements.
"""

from __future__ import annotations

import abc
import math
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.track import contact as ct
from vtts_jax.track import rail as rl
from vtts_jax.track import vehicle as vh
from vtts_jax.track.integrate import ZHAI_PHI, ZHAI_PSI, newmark_constants
from vtts_jax.track.irregularity import generate_profile, make_grid
from vtts_jax.track.params import TrackModel


class Geometry(NamedTuple):
    """Static layout of a run (numpy / Python)."""

    mesh: rl.RailMesh
    wheel_x0: np.ndarray  # (n_w,) wheel positions at t = 0 [m]
    n_sub: int  # steps per output interval
    n_out: int  # output intervals in the run
    stats_start_step: int
    x_profile: np.ndarray  # irregularity grid [m]


def rail_length_needed(model: TrackModel) -> float:
    """Rail length [m]: margin + train + distance run at max_speed + margin."""
    s, vp = model.settings, model.vehicle
    return 2.0 * s.margin + s.n_cars * vp.car_length + s.max_speed * s.duration


def geometry(model: TrackModel) -> Geometry:
    """The static layout. The irregularity grid covers the rail (which must be at least one
    longest wavelength long: checked by the config)."""
    s, vp, tp = model.settings, model.vehicle, model.track
    mesh = rl.make_mesh(rail_length_needed(model), tp.fastener_spacing, tp.elements_per_span)
    x_front0 = s.margin + s.n_cars * vp.car_length
    wheel_x0 = x_front0 + vh.train_wheel_offsets(vp, s.n_cars)
    n_sub = int(round(s.output_interval / s.dt))
    n_out = int(round(s.duration / s.output_interval))
    stats_start_step = int(math.ceil(s.stats_start / s.dt - 1e-9))
    x_profile = make_grid(0.0, mesh.length, s.profile_dx)
    return Geometry(mesh, wheel_x0, n_sub, n_out, stats_start_step, x_profile)


class Operators(eqx.Module):
    """Matrices and constants of one run (differentiable leaves)."""

    mv: Any
    cv: Any
    kv: Any
    fg: Any  # gravity minus K u_ref (the vehicle dofs are relative to u_ref)
    hv: Any  # Newmark: vehicle Khat^-1 (10x10); Zhai: M^-1 diagonal (10,)
    kb: Any
    mb: Any
    cd: Any
    hband: Any  # Newmark: wheel-column basis of the periodic part of Khat^-1 (pattern_basis)
    hop: Any  # Newmark: the same as a BlockOp; Zhai: lumped rail mass diagonal
    k_lin: Any
    g_hertz: Any
    p0: Any
    kf: Any
    cf: Any


def operators(model: TrackModel, geo: Geometry) -> Operators:
    """Assemble the vehicle and rail matrices for the model's method (pure, differentiable)."""
    s, vp, tp = model.settings, model.vehicle, model.track
    mv, cv, kv = vh.matrices(vp)
    # The vehicle state is carried relative to u_ref, the suspension sag under gravity with
    # the wheels at 0 (car body ~0.25 m): a float32 total displacement of 0.25 m has an ulp of
    # 3e-8 m, comparable with a step's increment, and the rounding biased the 6-car mean wheel
    # force by +0.3 %. fg_ref = f_g - K u_ref is the constant load of the relative problem.
    u_ref = vh.static_state(vp, s.gravity, jnp.zeros((1, 4), mv.dtype))[0]
    fg = vh.gravity_force(vp, s.gravity) - kv @ u_ref
    ei = tp.youngs_modulus * tp.second_moment
    m = tp.density * tp.area
    kb, mb, cd = rl.rail_matrices(
        geo.mesh, ei, m, tp.fastener_stiffness, tp.fastener_damping,
        lumped=(s.rail_mass == "lumped"),
    )
    p0 = vh.static_wheel_load(vp, s.gravity)
    g_hertz = ct.hertz_coefficient(vp.wheel_radius)
    k_lin = ct.linear_stiffness(vp.wheel_radius, p0)
    if s.method == "newmark":
        a = newmark_constants(s.dt)
        hv = jnp.linalg.inv(kv + a[0] * mv + a[1] * cv)
        khat = kb + a[0] * mb
        khat = khat.at[:, rl.B_BEAM].add(a[1] * cd)
        hfull, pattern = rl.inverse_band(geo.mesh, khat, s.inverse_halfband)
        hop = rl.BlockOp.from_band(hfull)
        hband = rl.pattern_basis(pattern)
    else:
        hv = 1.0 / jnp.diag(mv)
        hband = jnp.zeros((1, 1), kb.dtype)
        hop = mb[:, rl.B_BEAM]
    return Operators(mv, cv, kv, fg, hv, kb, mb, cd, hband, hop, k_lin, g_hertz, p0,
                     tp.fastener_stiffness, tp.fastener_damping)


def _advance_coord(idx, frac, inc):
    """Advance a position kept as (integer cell, fraction in [0, 1)) by ``inc`` cells (< 1).

    Wheel positions are carried this way instead of x = x0 + v t: in float32 the absolute
    x (hundreds of metres) has a rounding jitter of ~1e-5 m from step to step, which the stiff
    contact turns into force noise of tens of newtons through the irregularity slope, and a
    shape-function evaluation at an absolute coordinate can be fused inconsistently by XLA
    (cell index and fraction computed from differently rounded copies).
    """
    f = frac + inc
    k = jnp.floor(f)
    return idx + k.astype(idx.dtype), jnp.clip(f - k, 0.0, 1.0)


def _split_coord(x, h: float, n_cells: int):
    """(cell, fraction) of positions x [m] (numpy, float64) on cells of size h."""
    s = np.asarray(x, np.float64) / h
    i = np.clip(np.floor(s), 0, n_cells - 1)
    return i.astype(np.int32), s - i


def _contact_shape(mesh: rl.RailMesh, e, xi):
    """Shape functions (n_w, 4) and dofs (n_w, 4) of contact points in element e at xi."""
    e = jnp.clip(e, 0, mesh.n_elements - 1)
    nn = rl.hermite(xi, mesh.element_length)
    d = 2 * e[:, None] + jnp.arange(4, dtype=e.dtype)[None, :]
    return nn, d


def _profile_value(zp, i, t):
    """Catmull-Rom cubic interpolation of the profile grid at cell i, fraction t (the same
    formula as :func:`vtts_jax.track.irregularity.profile_at` with ``method="cubic"``).

    C1 continuous: the piecewise-linear interpolant has a slope kink at every grid node, which a
    wheel at speed v meets at v/dx (hundreds of Hz) and the stiff contact turns into spurious
    high-frequency force that also slows the time-step convergence.
    """
    m = zp.shape[0]
    i = jnp.clip(i, 0, m - 2)
    p0 = zp[jnp.maximum(i - 1, 0)]
    p1, p2 = zp[i], zp[i + 1]
    p3 = zp[jnp.minimum(i + 2, m - 1)]
    return p1 + 0.5 * t * (
        (p2 - p0) + t * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) + t * (3.0 * (p1 - p2) + p3 - p0))
    )


def _contact_force(model, ops, delta):
    if model.settings.contact == "hertz":
        return ct.hertz_force(delta, ops.g_hertz)
    return ops.k_lin * delta


def static_rail(model: TrackModel, geo: Geometry, ops: Operators, nn, d):
    """Static rail displacement (n_dof,) under P0 at every wheel (pure superposition of patch
    solutions: each wheel's load solved on +-static_patch_nodes nodes around it, free patch
    ends; error ~ exp(-lambda * patch half width), lambda the Winkler decay rate)."""
    mesh = geo.mesh
    npn = model.settings.static_patch_nodes
    q_nodes = min(2 * npn + 2, mesh.n_nodes)
    q = 2 * q_nodes
    e = d[:, 0] // 2

    def one(e_j, nn_j):
        ps = jnp.clip(e_j - npn, 0, mesh.n_nodes - q_nodes)
        kp = rl.band_to_dense(ops.kb, 2 * ps, q)
        loc = 2 * (e_j - ps) + jnp.arange(4)
        f = jnp.zeros(q, kp.dtype).at[loc].add(-ops.p0 * nn_j)
        u = jnp.linalg.solve(kp, f)
        return 2 * ps + jnp.arange(q), u

    idx, us = jax.vmap(one)(e, nn)
    return jnp.zeros(mesh.n_dof, us.dtype).at[idx.reshape(-1)].add(us.reshape(-1))


class Carry(NamedTuple):
    step: Any
    uv: Any
    vv: Any
    av: Any
    avp: Any
    ur: Any
    vr: Any
    ar: Any
    arp: Any
    fmax: Any
    fmin: Any
    fsum: Any
    fsq: Any
    count: Any
    ce: Any  # wheel element index (n_w,)
    cxi: Any  # wheel fraction in its element
    pe: Any  # wheel profile cell
    pxi: Any  # fraction in the profile cell


class Excitation(NamedTuple):
    """What drives one run: the train's speed and the rail's irregularity under it."""

    speed: Any  # () [m/s]
    x_profile: Any  # (n_p,) [m] grid of the irregularity profile
    z_profile: Any  # (n_p,) [m] the profile (AAR spectrum of the run's class and key)
    wheel_x0: Any  # (n_w,) [m] wheel positions at t = 0


class Start(NamedTuple):
    """A run's operators, excitation, initial (static) state and its forces at t = 0."""

    ops: Any  # Operators
    excitation: Excitation
    carry: Carry
    out0: tuple  # (wheel forces (n_w,), fastener forces (n_s,)) [N] at t = 0


def _fastener_forces(geo, ops, ur, vr):
    sd = 2 * geo.mesh.support_nodes
    return -(ops.kf * ur[sd] + ops.cf * vr[sd])


def _stats_update(c: Carry, f, p0, start_step):
    use = c.step >= start_step
    df = f - p0
    return c._replace(
        fmax=jnp.where(use, jnp.maximum(c.fmax, f), c.fmax),
        fmin=jnp.where(use, jnp.minimum(c.fmin, f), c.fmin),
        fsum=jnp.where(use, c.fsum + df, c.fsum),
        fsq=jnp.where(use, c.fsq + df * df, c.fsq),
        count=c.count + use.astype(c.count.dtype),
    )


def _wheel_block(gw, n_cars):
    """Block-diagonal (n_w, n_w) of the per-car 4x4 wheel block."""
    eye = jnp.eye(n_cars, dtype=gw.dtype)
    return jnp.kron(eye, gw)


def _coupled_pairs(model, mesh):
    """Static (i, j) wheel pairs whose rail influence windows overlap (|x_i - x_j| within the
    truncated band plus one element), diagonal included: int32 numpy arrays."""
    vp, s = model.vehicle, model.settings
    x = vh.train_wheel_offsets(vp, s.n_cars)
    reach = (0.5 * s.inverse_halfband + 3.0) * mesh.element_length
    i, j = np.nonzero(np.abs(x[:, None] - x[None, :]) <= reach)
    return i.astype(np.int32), j.astype(np.int32)


def _contact_system(model, mesh, ops, ce, cxi):
    """Shape functions, dofs, window starts, influence vectors h_j = Hr N_j^T (rows
    start_j .. start_j + 2wd + 3) and the compliance matrix A = N Hr N^T + Gw of the wheels."""
    nn, d = _contact_shape(mesh, ce, cxi)
    wd = model.settings.inverse_halfband
    length = 2 * wd + 4
    start = d[:, 0] - wd
    # the wheels are always >= margin from the rail ends, where Khat^-1 is periodic, so its
    # columns come from one period of rows
    eps = mesh.elements_per_span
    q = ops.hband[0] if eps == 1 else ops.hband[(d[:, 0] // 2) % eps]
    h = nn @ q if eps == 1 else jnp.einsum("wa,wal->wl", nn, q)
    # A_ij = N_i . h_j[d_i - start_j] only for the wheel pairs close enough to couple through
    # the truncated band (a static list: the wheel spacing is fixed)
    pi, pj = _coupled_pairs(model, mesh)
    idx = d[pi] - start[pj][:, None]  # (n_pairs, 4)
    ok = (idx >= 0) & (idx < length)
    vals = jnp.where(ok, h[pj[:, None], jnp.clip(idx, 0, length - 1)], 0.0)
    a_r = jnp.zeros((nn.shape[0], nn.shape[0]), h.dtype).at[pi, pj].set(
        jnp.sum(nn[pi] * vals, axis=1))
    gw = ops.hv[6:, 6:]
    a_mat = a_r + _wheel_block(gw, model.settings.n_cars)
    return nn, d, start, h, a_mat


def _solve_contact(model, ops, a_mat, cvec):
    """Contact forces F of the coupled Newmark step: F = P(cvec - A F).

    Linear: (I + Kcr A) F = Kcr cvec, by ``jacobi_iterations`` Jacobi sweeps when the build
    found the matrix diagonally dominant enough for them to converge to ~1e-12 (A's
    off-diagonal terms are wheel-to-wheel compliances through the rail and the suspension,
    orders of magnitude below the diagonal at metro time steps), else by a direct solve.
    Hertz: Newton from the linear solution, direct solves.
    """
    s = model.settings
    m = jnp.eye(a_mat.shape[0], dtype=a_mat.dtype) + ops.k_lin * a_mat
    rhs = ops.k_lin * cvec
    if s.jacobi_iterations > 0:
        diag = jnp.diagonal(m)
        off = m - jnp.diag(diag)
        f = rhs / diag
        for _ in range(s.jacobi_iterations):
            f = (rhs - off @ f) / diag
    else:
        f = jnp.linalg.solve(m, rhs)
    if s.contact == "hertz":
        eye = jnp.eye(a_mat.shape[0], dtype=a_mat.dtype)
        for _ in range(s.newton_iterations):
            delta = cvec - a_mat @ f
            res = f - ct.hertz_force(delta, ops.g_hertz)
            jac = eye + ct.hertz_tangent(delta, ops.g_hertz)[:, None] * a_mat
            f = f - jnp.linalg.solve(jac, res)
    return f


def jacobi_contraction(model: TrackModel) -> float:
    """max_i sum_{j != i} |M_ij| / M_ii of M = I + Kcr A over 8 train positions within one
    element (the wheel layout repeats every element): the Jacobi convergence factor."""
    geo = geometry(model)
    ce, cxi = _split_coord(geo.wheel_x0, geo.mesh.element_length, geo.mesh.n_elements)

    @eqx.filter_jit
    def mats(model):
        ops = operators(model, geo)
        xis = (jnp.asarray(cxi, ops.kb.dtype)[None, :] + jnp.arange(8)[:, None] / 8.0) % 1.0
        a = jax.vmap(lambda xi: _contact_system(model, geo.mesh, ops, jnp.asarray(ce), xi)[4])(
            xis)
        return a, ops.k_lin

    a_mats, k_lin = mats(model)
    m = np.eye(a_mats.shape[1])[None] + float(k_lin) * np.asarray(a_mats, np.float64)
    dg = np.abs(np.diagonal(m, axis1=1, axis2=2))
    return float(np.max((np.abs(m).sum(axis=2) - dg) / dg))


def _newmark_step(model, geo, ops, exc: Excitation, c: Carry):
    speed, zp = exc.speed, exc.z_profile
    s = model.settings
    mesh = geo.mesh
    nc = s.n_cars
    a = newmark_constants(s.dt)
    ce, cxi = _advance_coord(c.ce, c.cxi, speed * s.dt / mesh.element_length)
    pe, pxi = _advance_coord(c.pe, c.pxi, speed * s.dt / model.settings.profile_dx)
    eta = _profile_value(zp, pe, pxi)
    # vehicle prediction without contact force
    # incremental form Khat du = f1 - K u + M (a2 v + a3 a) + C (a4 v + a5 a): the total form
    # (Khat u1 = f1 + a0 M u + ...) loses gravity against a0 M u in float32
    rhs_v = ops.fg - c.uv @ ops.kv + (a[2] * c.vv + a[3] * c.av) @ ops.mv + (
        a[4] * c.vv + a[5] * c.av) @ ops.cv
    uv_free = c.uv + rhs_v @ ops.hv
    zw_free = uv_free[:, 6:].reshape(-1)
    # rail prediction without contact force
    rhs_r = rl.band_matvec(ops.mb, a[2] * c.vr + a[3] * c.ar) + ops.cd * (
        a[4] * c.vr + a[5] * c.ar) - rl.band_matvec(ops.kb, c.ur)
    ur_free = c.ur + ops.hop(rhs_r)
    nn, d, start, h, a_mat = _contact_system(model, mesh, ops, ce, cxi)
    length = h.shape[1]
    cvec = jnp.sum(nn * ur_free[d], axis=1) + eta - zw_free
    f = _solve_contact(model, ops, a_mat, cvec)
    rows = jnp.clip(start[:, None] + jnp.arange(length)[None, :], 0, mesh.n_dof - 1)
    ur1 = ur_free.at[rows.reshape(-1)].add((-f[:, None] * h).reshape(-1))
    uv1 = uv_free + f.reshape(nc, 4) @ ops.hv[6:, :]
    av1 = a[0] * (uv1 - c.uv) - a[2] * c.vv - a[3] * c.av
    vv1 = c.vv + a[6] * c.av + a[7] * av1
    ar1 = a[0] * (ur1 - c.ur) - a[2] * c.vr - a[3] * c.ar
    vr1 = c.vr + a[6] * c.ar + a[7] * ar1
    c = c._replace(step=c.step + 1, uv=uv1, vv=vv1, av=av1, avp=c.av, ur=ur1, vr=vr1, ar=ar1,
                   arp=c.ar, ce=ce, cxi=cxi, pe=pe, pxi=pxi)
    return _stats_update(c, f, ops.p0, geo.stats_start_step), f


class TrackIntegrator(abc.ABC):
    """A time integrator of the coupled vehicle-track system:
    ``step(model, geo, ops, excitation, carry) -> (carry', wheel forces (n_w,) [N])``, one
    step of ``settings.dt``; :data:`INTEGRATORS` maps ``simulation.method`` to it."""

    name: str = ""

    @staticmethod
    @abc.abstractmethod
    def step(model, geo, ops, exc: Excitation, c: Carry):
        """One step of the integrator (each subclass binds its own step function)."""


class Newmark(TrackIntegrator):
    """Newmark beta = 1/4, gamma = 1/2 with the contact forces solved exactly in the coupled
    step (the paper's Eqs. 2-8; module docstring)."""

    name = "newmark"
    step = staticmethod(_newmark_step)


def _zhai_forces(model, geo, ops, zp, ce, cxi, pe, pxi, uv, ur):
    nn, d = _contact_shape(geo.mesh, ce, cxi)
    eta = _profile_value(zp, pe, pxi)
    delta = jnp.sum(nn * ur[d], axis=1) + eta - uv[:, 6:].reshape(-1)
    return _contact_force(model, ops, delta), nn, d


def _zhai_accel(model, geo, ops, f, nn, d, uv, vv, ur, vr):
    nc = model.settings.n_cars
    fr = jnp.zeros(geo.mesh.n_dof, ur.dtype).at[d.reshape(-1)].add((-f[:, None] * nn).reshape(-1))
    ar = (fr - rl.band_matvec(ops.kb, ur) - ops.cd * vr) / ops.hop
    fv = ops.fg - uv @ ops.kv - vv @ ops.cv
    fv = fv.at[:, 6:].add(f.reshape(nc, 4))
    av = fv * ops.hv
    return av, ar


def _zhai_step(model, geo, ops, exc: Excitation, c: Carry):
    speed, zp = exc.speed, exc.z_profile
    dt = model.settings.dt
    dt2 = dt * dt
    uv1 = c.uv + c.vv * dt + ((0.5 + ZHAI_PSI) * c.av - ZHAI_PSI * c.avp) * dt2
    vv1 = c.vv + ((1.0 + ZHAI_PHI) * c.av - ZHAI_PHI * c.avp) * dt
    ur1 = c.ur + c.vr * dt + ((0.5 + ZHAI_PSI) * c.ar - ZHAI_PSI * c.arp) * dt2
    vr1 = c.vr + ((1.0 + ZHAI_PHI) * c.ar - ZHAI_PHI * c.arp) * dt
    ce, cxi = _advance_coord(c.ce, c.cxi, speed * dt / geo.mesh.element_length)
    pe, pxi = _advance_coord(c.pe, c.pxi, speed * dt / model.settings.profile_dx)
    f, nn, d = _zhai_forces(model, geo, ops, zp, ce, cxi, pe, pxi, uv1, ur1)
    av1, ar1 = _zhai_accel(model, geo, ops, f, nn, d, uv1, vv1, ur1, vr1)
    c = c._replace(step=c.step + 1, uv=uv1, vv=vv1, av=av1, avp=c.av, ur=ur1, vr=vr1, ar=ar1,
                   arp=c.ar, ce=ce, cxi=cxi, pe=pe, pxi=pxi)
    return _stats_update(c, f, ops.p0, geo.stats_start_step), f


class Zhai(TrackIntegrator):
    """Zhai's explicit two-step method (lumped rail mass), contact forces from the predicted
    displacements."""

    name = "zhai"
    step = staticmethod(_zhai_step)


#: ``simulation.method`` -> its integrator
INTEGRATORS: dict[str, TrackIntegrator] = {c.name: c() for c in (Newmark, Zhai)}


def prepare(model: TrackModel, speed, track_class, key) -> tuple[Geometry, Start]:
    """Geometry and the :class:`Start` of one run (operators, excitation, static state)."""
    geo = geometry(model)
    ops = operators(model, geo)
    dtype = ops.kb.dtype
    speed = jnp.asarray(speed, dtype)
    xp = jnp.asarray(geo.x_profile, dtype)
    zp = generate_profile(key, xp, track_class, model.irregularity.wavelength_min,
                          model.irregularity.wavelength_max, model.irregularity.k).astype(dtype)
    wx0 = jnp.asarray(geo.wheel_x0, dtype)
    ce0, cxi0 = _split_coord(geo.wheel_x0, geo.mesh.element_length, geo.mesh.n_elements)
    pe0, pxi0 = _split_coord(geo.wheel_x0 - geo.x_profile[0],
                             (geo.x_profile[-1] - geo.x_profile[0]) / (len(geo.x_profile) - 1),
                             len(geo.x_profile) - 1)
    ce0, pe0 = jnp.asarray(ce0), jnp.asarray(pe0)
    cxi0, pxi0 = jnp.asarray(cxi0, dtype), jnp.asarray(pxi0, dtype)
    nn, d = _contact_shape(geo.mesh, ce0, cxi0)
    ur0 = static_rail(model, geo, ops, nn, d)
    eta0 = _profile_value(zp, pe0, pxi0)
    delta0 = ct.static_compression(model.settings.contact, ops.p0, ops.g_hertz, ops.k_lin)
    zw0 = jnp.sum(nn * ur0[d], axis=1) + eta0 - delta0
    nc = model.settings.n_cars
    u_ref = vh.static_state(model.vehicle, model.settings.gravity, jnp.zeros((1, 4), dtype))
    uv0 = vh.static_state(model.vehicle, model.settings.gravity, zw0.reshape(nc, 4)) - u_ref
    f0 = _contact_force(model, ops, jnp.sum(nn * ur0[d], axis=1) + eta0 - zw0)
    fv = (ops.fg - uv0 @ ops.kv).at[:, 6:].add(f0.reshape(nc, 4))
    av0 = fv / jnp.diag(ops.mv)
    zr = jnp.zeros_like(ur0)
    nw = wx0.shape[0]
    big = jnp.asarray(jnp.finfo(dtype).max, dtype)
    carry = Carry(
        step=jnp.asarray(0, jnp.int32), uv=uv0, vv=jnp.zeros_like(uv0), av=av0, avp=av0,
        ur=ur0, vr=zr, ar=zr, arp=zr,
        fmax=jnp.full(nw, -big), fmin=jnp.full(nw, big), fsum=jnp.zeros(nw, dtype),
        fsq=jnp.zeros(nw, dtype), count=jnp.zeros((), jnp.int32),
        ce=ce0, cxi=cxi0, pe=pe0, pxi=pxi0,
    )
    out0 = (f0, _fastener_forces(geo, ops, ur0, zr))
    return geo, Start(ops, Excitation(speed, xp, zp, wx0), carry, out0)


def advance(model: TrackModel, geo: Geometry, ops: Operators, exc: Excitation, carry: Carry,
            n_out: int):
    """Run ``n_out`` output intervals; returns (carry, wheel forces (n_out, n_w), fastener
    forces (n_out, n_s) or None)."""
    step = INTEGRATORS[model.settings.method].step
    record = model.settings.record_fasteners

    def inner(c, _):
        return step(model, geo, ops, exc, c)

    @jax.checkpoint
    def outer_body(c):
        c, fs = jax.lax.scan(inner, c, None, length=geo.n_sub)
        return c, fs[-1]

    def outer(c, _):
        c, f = outer_body(c)
        fast = _fastener_forces(geo, ops, c.ur, c.vr) if record else None
        return c, (f, fast)

    carry, (fw, ff) = jax.lax.scan(outer, carry, None, length=n_out)
    return carry, fw, ff


def summarize(carry: Carry):
    """Per-wheel max, min, mean, std [N] over the statistics window."""
    n = jnp.maximum(carry.count, 1).astype(carry.fsum.dtype)
    m1 = carry.fsum / n
    var = jnp.maximum(carry.fsq / n - m1 * m1, 0.0)
    return {"max": carry.fmax, "min": carry.fmin, "mean_dyn": m1, "std": jnp.sqrt(var)}


def simulate(model: TrackModel, speed, track_class, key) -> dict:
    """Run one scenario. Pure; jit with :func:`~vtts_jax.track.runners.simulate_jit`, vmap over
    speed [m/s], track_class (1..6) and key.

    Returns a dict: ``t`` (n_t,) [s]; ``wheel_force`` (n_w, n_t) [N, compression positive];
    ``fastener_force`` (n_s, n_t) [N, pushing the base down positive] (if
    ``settings.record_fasteners``); ``support_x`` (n_s,) [m]; ``irregularity_x``,
    ``irregularity_z`` [m]; ``static_wheel_load`` [N]; per-wheel statistics over
    t >= stats_start: ``max``, ``min``, ``mean``, ``std`` [N] (n_w,).
    """
    geo, start = prepare(model, speed, track_class, key)
    carry, fw, ff = advance(model, geo, start.ops, start.excitation, start.carry, geo.n_out)
    return finish(model, geo, start, carry, [fw], [ff])


def finish(model: TrackModel, geo: Geometry, start: Start, carry: Carry, fws, ffs) -> dict:
    """The output dict of :func:`simulate` from the start, the final carry and the forces of
    every piece the run was advanced in (``fws``, ``ffs``: lists of (n, n_w), (n, n_s))."""
    ops, out0 = start.ops, start.out0
    st = summarize(carry)
    dtype = ops.kb.dtype
    n_t = 1 + sum(f.shape[0] for f in fws)
    t = jnp.arange(n_t, dtype=dtype) * model.settings.output_interval
    wheel = jnp.concatenate([out0[0][None]] + list(fws), axis=0).T
    out = {
        "t": t,
        "wheel_force": wheel,
        "support_x": jnp.asarray(geo.mesh.support_x, dtype),
        "irregularity_x": start.excitation.x_profile,
        "irregularity_z": start.excitation.z_profile,
        "static_wheel_load": ops.p0,
        "max": st["max"],
        "min": st["min"],
        "mean": ops.p0 + st["mean_dyn"],
        "std": st["std"],
        "rms_dynamic": jnp.sqrt(st["std"] ** 2 + st["mean_dyn"] ** 2),
    }
    if model.settings.record_fasteners:
        out["fastener_force"] = jnp.concatenate([out0[1][None]] + list(ffs), axis=0).T
    out["finite"] = jnp.all(jnp.isfinite(wheel))
    return out
