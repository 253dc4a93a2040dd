"""Lamb's problem for the FE soil model's verification: the closed-form step response
(:mod:`vtts_jax.verification.lamb_closed_form`, re-exported here) convolved with a source, and
the helpers of the FE verification (configs/verification/lamb.toml).

- the **response to a band-limited force** ``F_z(t) = P f(t)`` by the convolution
  ``u(t) = int_0^t G_step(t - s) df(s)``, evaluated by Gauss-Legendre quadrature on the pieces
  between the P, S and Rayleigh arrivals, with a change of variables that removes the inverse
  square-root singularities at the Rayleigh arrival (see :func:`convolved_response`), for the
  sources :class:`Ricker` and :class:`SmoothRamp` (numpy, float64, with their derivatives);
- :func:`lamb_case` reads the reference parameters off a soil config, :func:`solve_config` runs
  it through the solver's Python API, :func:`compare_with_reference` gives the errors.

Sign convention and references: :mod:`vtts_jax.verification.lamb_closed_form`.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.verification.lamb_closed_form import (  # noqa: F401  (re-exported: one definition)
    NU_MAX,
    NU_MIN,
    HalfSpace,
    LambConstants,
    carlson_rc,
    carlson_rf,
    carlson_rj,
    check_distance,
    ellipk,
    ellippi_plus,
    lamb_constants,
    step_response,
    step_response_dimensionless,
)


class Ricker(eqx.Module):
    """Ricker wavelet force f(t) = A (1 - 2 a^2) exp(-a^2), a = pi f0 (t - t0) [N].

    ``peak_frequency`` f0 [Hz] is the peak of its amplitude spectrum; ``delay`` t0 [s] (default
    1.5/f0, where |f(0)| < 1e-8 A). The force is taken as zero before t = 0 (the jump f(0) is kept
    in the convolution). Its spectrum (f/f0)^2 exp(1 - (f/f0)^2) is 3.3% of the peak at 2.5 f0.
    """

    peak_frequency: float
    delay: float | None = None
    amplitude: float = 1.0

    @property
    def t0(self) -> float:
        return 1.5 / self.peak_frequency if self.delay is None else self.delay

    def value(self, t: Any) -> np.ndarray:
        a2 = (math.pi * self.peak_frequency * (np.asarray(t, dtype=float) - self.t0)) ** 2
        return np.where(np.asarray(t) >= 0, self.amplitude * (1 - 2 * a2) * np.exp(-a2), 0.0)

    def derivative(self, t: Any) -> np.ndarray:
        """df/dt [N/s] for t > 0."""
        w = math.pi * self.peak_frequency
        s = np.asarray(t, dtype=float) - self.t0
        a2 = (w * s) ** 2
        d = self.amplitude * 2 * w * w * s * (2 * a2 - 3) * np.exp(-a2)
        return np.where(np.asarray(t) >= 0, d, 0.0)

    @property
    def support(self) -> tuple[float, float]:
        """[0, t_end]: beyond t0 + 6.5/(pi f0) the wavelet is below 1e-16 of its peak."""
        return 0.0, self.t0 + 6.5 / (math.pi * self.peak_frequency)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return ()


class SmoothRamp(eqx.Module):
    """Smoothed step force: f = A s^3 (10 - 15 s + 6 s^2), s = t / rise_time in [0, 1]; f = A after.

    C^2 at both ends; f' = 30 A s^2 (1 - s)^2 / rise_time. The response tends to the static
    Boussinesq displacement (a test of the convolution's long-time behaviour).
    """

    rise_time: float
    amplitude: float = 1.0

    def value(self, t: Any) -> np.ndarray:
        s = np.clip(np.asarray(t, dtype=float) / self.rise_time, 0.0, 1.0)
        return self.amplitude * s**3 * (10 - 15 * s + 6 * s * s)

    def derivative(self, t: Any) -> np.ndarray:
        s = np.asarray(t, dtype=float) / self.rise_time
        inside = (s > 0) & (s < 1)
        return np.where(inside, 30 * self.amplitude * s * s * (1 - s) ** 2 / self.rise_time, 0.0)

    @property
    def support(self) -> tuple[float, float]:
        return 0.0, self.rise_time

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return ()


def _smoothstep_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre on [0, 1] composed with phi(u) = 3u^2 - 2u^3 (phi' = 6u(1-u)).

    The map clusters nodes quadratically at both ends of every piece, which turns an inverse
    square-root endpoint singularity into a smooth integrand and tames (x log x) kinks, so the
    rule converges fast on the pieces of the step response.
    """
    xg, wg = np.polynomial.legendre.leggauss(n)
    u = 0.5 * (xg + 1)
    w = 0.5 * wg
    return 3 * u * u - 2 * u**3, w * 6 * u * (1 - u)


def convolved_response(
    half_space: HalfSpace,
    r: float,
    t: Any,
    source: Any,
    *,
    n_gauss: int = 48,
) -> tuple[np.ndarray, np.ndarray]:
    """Surface displacement (u_z, u_r) [m] at distance r [m] under F_z(t) = source.value(t) [N].

    ``u(t) = f(0) G(t) + int_{t_P}^{t} G(s) f'(t - s) ds`` with G the step response per newton
    (:func:`step_response`) and f zero before t = 0. The integration range
    ``[max(t_P, t - t_end), t]`` (``source.support = (0, t_end)``) is cut at t_S, t_R and at
    ``t - b`` for the source's breakpoints b; every piece gets ``n_gauss`` Gauss-Legendre nodes
    through the end-clustering map of :func:`_smoothstep_nodes`. The inverse square-root
    singularities at t_R (both components) sit at piece ends, where the map makes the integrand
    smooth; the convergence in ``n_gauss`` is tested (tests/verification/test_lamb_reference.py):
    at 48 nodes the relative error is below 1e-9.

    ``source`` needs ``value(t)``, ``derivative(t)``, ``support`` and ``breakpoints`` (see
    :class:`Ricker`, :class:`SmoothRamp`). Sign convention as :func:`step_response`.
    """
    check_distance(r)
    if not (isinstance(n_gauss, int) and 2 <= n_gauss <= 1024):
        raise ConfigError(f"n_gauss = {n_gauss!r} is out of range: allowed integers 2..1024")
    t = np.atleast_1d(np.asarray(t, dtype=float))
    tp, ts, tr = half_space.arrivals(r)
    s0, s1 = source.support
    if s0 != 0.0:
        raise ConfigError(f"source support must start at t = 0, got {s0!r}")
    u_nodes, w_nodes = _smoothstep_nodes(n_gauss)
    # piece edges per output time: lo, hi and every candidate cut, clipped into [lo, hi]
    lo = np.maximum(tp, t - s1)[:, None]
    hi = t[:, None]
    cuts = [np.full_like(t, ts), np.full_like(t, tr)] + [t - b for b in source.breakpoints]
    edges = np.concatenate([lo, np.clip(np.stack(cuts, axis=1), lo, np.maximum(lo, hi)),
                            np.maximum(lo, hi)], axis=1)
    edges = np.sort(edges, axis=1)
    a, b = edges[:, :-1], edges[:, 1:]  # (n_t, n_pieces); empty pieces have a == b
    width = b - a
    s = a[..., None] + width[..., None] * u_nodes  # (n_t, n_pieces, n_gauss)
    wts = width[..., None] * w_nodes
    live = wts > 0
    gz = np.zeros_like(s)
    gr = np.zeros_like(s)
    if np.any(live):
        gz_l, gr_l = step_response(half_space, r, s[live])
        gz[live], gr[live] = gz_l, gr_l
    fprime = np.where(live, source.derivative(np.where(live, t[:, None, None] - s, 0.0)), 0.0)
    uz = np.sum(wts * gz * fprime, axis=(1, 2))
    ur = np.sum(wts * gr * fprime, axis=(1, 2))
    f0 = float(source.value(0.0))
    if f0 != 0.0:
        gz0, gr0 = step_response(half_space, r, t)
        uz, ur = uz + f0 * gz0, ur + f0 * gr0
    return uz, ur


def relative_l2_error(u: Any, u_ref: Any) -> float:
    """||u - u_ref||_2 / ||u_ref||_2 over a whole record (same time samples)."""
    u, u_ref = np.asarray(u, dtype=float), np.asarray(u_ref, dtype=float)
    return float(np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref))


# ------------------------------------------------------------------------------------------
# FE verification helpers: the reference for a soil config, the comparison with a run
# ------------------------------------------------------------------------------------------
class LambCase(eqx.Module):
    """The Lamb problem a soil config describes (from its geometry and run tables).

    ``half_space`` from the single material; ``source`` the load's Ricker with the amplitude of
    the FULL model (the config's amplitude times 2 per symmetry plane through the load);
    ``load_xyz`` the load point [m]; ``symmetry_factor`` that multiplier.
    """

    half_space: HalfSpace
    source: Ricker
    load_xyz: tuple[float, float, float] = eqx.field(static=True)
    symmetry_factor: float = eqx.field(static=True)


def lamb_case(cfg: dict[str, Any]) -> LambCase:
    """Check that a loaded soil config is a Lamb problem and return its reference parameters.

    Requirements (each refused with a ConfigError naming the key): ``domain.kind = "halfspace"``,
    one material, no damping (``damping_ratio = 0``), one vertical point load on the surface
    (z = 0) with a Ricker time function.
    """
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run

    spec = parse_geometry(cfg)
    run = parse_run(cfg)
    if spec.kind != "halfspace":
        raise ConfigError(f"config key 'domain.kind' = {spec.kind!r}: Lamb needs 'halfspace'")
    if len(spec.materials) != 1:
        raise ConfigError(
            f"config key 'layers': Lamb's problem needs one material, got {list(spec.materials)}"
        )
    (name, mat), = spec.materials.items()
    if mat["damping_ratio"] != 0.0:
        raise ConfigError(
            f"config key 'materials.{name}.damping_ratio' = {mat['damping_ratio']!r}: the "
            "closed form is elastic, allowed 0"
        )
    hs = HalfSpace.from_moduli(mat["youngs_modulus"], mat["poisson_ratio"], mat["density"])
    points = run["loads"]["point"]
    if len(points) != 1 or run["loads"]["moving"]:
        raise ConfigError("config key 'loads': Lamb's problem needs exactly one [[loads.point]]")
    p = points[0]
    if p["component"] != "z" or p["time_function"] != "ricker":
        raise ConfigError(
            "config key 'loads.point[0]': Lamb's reference needs component = 'z' and "
            f"time_function = 'ricker', got {p['component']!r} and {p['time_function']!r}"
        )
    x, y, z = p["position"]
    if z != 0.0:
        raise ConfigError(f"config key 'loads.point[0].position' z = {z!r}: allowed 0 (surface)")
    factor = 1.0
    if spec.domain["half_model"] and y == 0.0:
        factor *= 2.0
    if run["solver"].symmetry_x0 and x == spec.domain["x_min"]:
        factor *= 2.0
    src = Ricker(p["f0"], p["t0"], factor * p["amplitude"])
    return LambCase(hs, src, (float(x), float(y), float(z)), factor)


def compare_with_reference(
    case: LambCase, t: Any, coords: Any, displacement: Any, *, n_gauss: int = 48
) -> list[dict[str, Any]]:
    """Relative L2 errors of FE surface records against the convolved closed form.

    ``t`` (n_t,) [s], ``coords`` (n_rec, 3) [m] (on the surface), ``displacement``
    (n_rec, n_t, 3) [m]. Returns one dict per receiver: r [m], the errors of u_z and u_r over
    the whole record, the peak of each reference component, the FE tangential displacement's
    peak relative to the radial peak (zero for an axisymmetric field), and the arrays
    (``uz_fe``, ``ur_fe``, ``uz_ref``, ``ur_ref``).
    """
    t = np.asarray(t, dtype=float)
    coords = np.asarray(coords, dtype=float)
    disp = np.asarray(displacement, dtype=float)
    out = []
    x0, y0, _ = case.load_xyz
    for i, (x, y, z) in enumerate(coords):
        if abs(z) > 1e-9:
            raise ConfigError(f"receiver {i} at z = {z!r}: the reference is on the surface z = 0")
        dx, dy = x - x0, y - y0
        r = math.hypot(dx, dy)
        ex, ey = dx / r, dy / r
        ur_fe = ex * disp[i, :, 0] + ey * disp[i, :, 1]
        ut_fe = -ey * disp[i, :, 0] + ex * disp[i, :, 1]
        uz_fe = disp[i, :, 2]
        uz_ref, ur_ref = convolved_response(case.half_space, r, t, case.source, n_gauss=n_gauss)
        out.append({
            "r": r,
            "coords": (float(x), float(y), float(z)),
            "error_uz": relative_l2_error(uz_fe, uz_ref),
            "error_ur": relative_l2_error(ur_fe, ur_ref),
            "peak_uz_ref": float(np.max(np.abs(uz_ref))),
            "peak_ur_ref": float(np.max(np.abs(ur_ref))),
            "tangential_over_radial_peak": float(np.max(np.abs(ut_fe)) / np.max(np.abs(ur_ref))),
            "uz_fe": uz_fe, "ur_fe": ur_fe, "uz_ref": uz_ref, "ur_ref": ur_ref,
        })
    return out


def solve_config(
    cfg: dict[str, Any], *, element_size: float | None = None, progress: bool = False
) -> Any:
    """Run a loaded soil config through the Python API (optionally at another element size).

    Builds the mesh, loads and receivers as ``vtts soil`` does and returns the
    :class:`~vtts_jax.soil.solver.result.SimulationResult` (plus ``info['mesh']``). Used by the
    Lamb verification test and benchmarks/lamb_study.py for the convergence study.
    """
    import copy

    import jax

    from vtts_jax.soil.factory import from_config
    from vtts_jax.soil.run_config import parse_run

    cfg = copy.deepcopy(cfg)
    if element_size is not None:
        cfg.setdefault("mesh", {})["element_size"] = float(element_size)
    float64 = parse_run(cfg)["time"].dtype == "float64"
    with jax.enable_x64(float64):
        solver, run, _ = from_config(cfg)
        res = solver.run(solver.n_steps_for(run["time"].duration), progress=progress)
    res.info["mesh"] = solver.mesh
    res.info["names"] = list(solver.receiver_names)
    return res
