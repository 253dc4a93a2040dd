"""What a track run may be given and what it gives back: the speed a model's rail can carry,
the explicit method's step limit, and the checks of a run's arguments (before) and forces
(after), each naming the argument or the time and the wheel (docs/reliability.md)."""

from __future__ import annotations

import math
import warnings

import jax
import numpy as np

from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.track import contact as ct
from vtts_jax.track import rail as rl
from vtts_jax.track import vehicle as vh
from vtts_jax.track.integrate import zhai_critical_omega_dt
from vtts_jax.track.params import TrackModel


def concrete_value(x):
    """numpy value of ``x``, or None when it is traced (inside jit/vmap/grad: not checkable)."""
    if isinstance(x, jax.core.Tracer):
        return None
    try:
        return np.asarray(x)
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None


#: Highest speed accepted by the API [m/s] (the config's range of scenario.speed_kmh).
MAX_SPEED = 200.0 / 3.6


def end_clearance(model: TrackModel) -> float:
    """Least distance [m] the front wheel must keep from the rail's far end: ten Winkler decay
    lengths 1/lambda, or the truncated Khat^-1 band, whichever is longer (beyond them the end is
    invisible to the wheels, the band inverse periodic)."""
    s, tp = model.settings, model.track
    try:
        ei = float(tp.youngs_modulus) * float(tp.second_moment)
        kpl = float(tp.fastener_stiffness) / tp.fastener_spacing
        decay = 10.0 / (kpl / (4.0 * ei)) ** 0.25
    except (TypeError, jax.errors.ConcretizationTypeError):
        decay = 10.0  # traced parameters (under grad): a fixed 10 m
    band = 0.5 * s.inverse_halfband * tp.fastener_spacing / tp.elements_per_span
    return max(decay, band)


def speed_limit(model: TrackModel) -> float:
    """Fastest speed [m/s] this model's rail can carry: settings.max_speed (what it was sized
    for) plus what the margin allows while the front wheel stays :func:`end_clearance` from the
    rail's end over the whole run (capped at :data:`MAX_SPEED`)."""
    s = model.settings
    slack = max(s.margin - end_clearance(model), 0.0) / s.duration
    return min(float(s.max_speed) + slack, MAX_SPEED)


def check_arguments(model: TrackModel, speed, track_class, where: str = "simulate") -> None:
    """Refuse speeds [m/s] that are not finite or outside (0, :func:`speed_limit`] (the rail is
    sized for settings.max_speed; a faster train eats into the margin and, beyond the limit,
    comes near the rail's end or runs off it: forces of 1e38 N and NaN) and classes that are not
    integers 1..6, with a ConfigError (a ValueError) naming the argument, the index, the value
    and the range. A speed above max_speed but within the limit runs with a UserWarning.

    Checks concrete values only; traced values (the call is inside a user's jit, vmap or grad)
    pass unchecked: there the result's ``finite`` flag says whether the forces are valid."""
    s = model.settings
    v_max = float(s.max_speed)
    sp = concrete_value(speed)
    if sp is not None:
        sp = np.atleast_1d(sp).astype(float)
        v_lim = speed_limit(model)
        bad = ~np.isfinite(sp) | (sp <= 0) | (sp > v_lim * (1 + 1e-6))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            idx = f"[{i}]" if np.ndim(speed) else ""
            raise ConfigError(
                f"{where}: speed{idx} = {sp[i]:.6g} m/s ({sp[i] * 3.6:.4g} km/h) is out of range: "
                f"allowed (0, {v_lim:.6g}] m/s ({v_lim * 3.6:.4g} km/h): the rail is sized for "
                f"max_speed = {v_max * 3.6:.4g} km/h over {s.duration:g} s, with {s.margin:g} m "
                f"of margin of which the front wheel must keep {end_clearance(model):.3g} m "
                "(build the model with simulation.max_speed_kmh >= the fastest speed of a sweep)"
            )
        over = sp > v_max * (1 + 1e-6)
        if over.any():
            i = int(np.flatnonzero(over)[0])
            idx = f"[{i}]" if np.ndim(speed) else ""
            gap = s.margin - (sp[over].max() - v_max) * s.duration
            warnings.warn(
                f"{where}: speed{idx} = {sp[i] * 3.6:.4g} km/h is above the max_speed "
                f"{v_max * 3.6:.4g} km/h the rail was sized for: the front wheel ends "
                f"{gap:.3g} m from the rail's end (margin {s.margin:g} m; "
                f"{end_clearance(model):.3g} m needed), so the forces are valid, but size the "
                "rail with simulation.max_speed_kmh", UserWarning, stacklevel=3)
    cl = concrete_value(track_class)
    if cl is not None:
        cl = np.atleast_1d(cl)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(cl.astype(float)) | (cl != np.round(cl)) | (cl < 1) | (cl > 6)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            idx = f"[{i}]" if np.ndim(track_class) else ""
            raise ConfigError(f"{where}: track_class{idx} = {cl[i]:g} is out of range: allowed "
                              "integers 1..6 (AAR classes)")


def check_result(model: TrackModel, out: dict, where: str = "simulate") -> dict:
    """Raise :class:`~vtts_jax.config.SimulationError` naming the first time, wheel (and batch
    entry) where a wheel-rail force is NaN or Inf; traced results pass (see
    :func:`check_arguments`). Returns ``out``."""
    ok = concrete_value(out["finite"])
    if ok is None or bool(np.all(ok)):
        return out
    wf = np.asarray(out["wheel_force"])
    t = np.asarray(out["t"])
    bad = ~np.isfinite(wf)
    if wf.ndim == 3:  # batch (n_batch, n_w, n_t)
        b = int(np.flatnonzero(bad.any(axis=(1, 2)))[0])
        wf, bad, t = wf[b], bad[b], t[b] if t.ndim == 2 else t
        entry = f" (batch entry {b})"
    else:
        entry = ""
    raise SimulationError(nonfinite_message(wf, bad, t, where + entry))


def nonfinite_message(wf, bad, t, where: str) -> str:
    k = int(np.flatnonzero(bad.any(axis=0))[0])
    w = int(np.flatnonzero(bad[:, k])[0])
    return (f"{where}: the wheel-rail force became {wf[w, k]} at t = {t[k]:.6g} s, wheel "
            f"{w + 1} (car {w // 4 + 1}, wheel {w % 4 + 1} of the car): the run diverged "
            "(check the time step and the parameters)")


def check_chunk(model: TrackModel, fw, done: int) -> None:
    """SimulationError at the first NaN/Inf wheel force of a chunk (fw: (n, n_w)), if any."""
    fw = concrete_value(fw)
    if fw is None or np.isfinite(fw).all():
        return
    t = (done + 1 + np.arange(fw.shape[0])) * model.settings.output_interval
    raise SimulationError(nonfinite_message(fw.T, ~np.isfinite(fw.T), t, "vtts forces"))


def explicit_dt_limit(model: TrackModel) -> float:
    """Stability limit [s] of Zhai's explicit method for this model (numpy, concrete values).

    omega_max is the largest natural frequency of the assembled undamped system with the
    contact spring Kcr added at every rail translation dof (wherever a wheel may be) and at every
    wheel: the rail part from the lumped-mass eigenproblem of an end patch and an interior patch
    of the real mesh (the ends have half the nodal mass, so they bound it), the vehicle part
    from its 10x10 eigenproblem. Limit = Omega_crit / omega_max with Omega_crit from
    :func:`~vtts_jax.track.integrate.zhai_critical_omega_dt`. Damping is ignored (it is light).
    """
    s, vp, tp = model.settings, model.vehicle, model.track
    p0 = float(vh.static_wheel_load(vp, s.gravity))
    kcr = float(ct.linear_stiffness(vp.wheel_radius, p0))
    if s.contact == "hertz":
        # the Hertz tangent grows with the load; allow up to 3 P0
        kcr *= 3.0 ** (1.0 / 3.0)
    patch = rl.make_mesh(40 * tp.fastener_spacing, tp.fastener_spacing, tp.elements_per_span)
    with jax.enable_x64(True):
        kb, mb, _ = rl.rail_matrices(
            patch, float(tp.youngs_modulus) * float(tp.second_moment),
            float(tp.density) * float(tp.area), float(tp.fastener_stiffness), 0.0, lumped=True,
        )
        k = np.array(rl.band_dense(kb), dtype=np.float64)
        mdiag = np.array(mb[:, rl.B_BEAM], dtype=np.float64)
        mv, _, kv = vh.matrices(jax.tree_util.tree_map(
            lambda x: np.float64(x) if isinstance(x, float | int) else np.asarray(x, np.float64),
            vp))
        kv = np.array(kv, dtype=np.float64)
        mvd = np.diag(np.array(mv, dtype=np.float64))
    k[np.arange(0, k.shape[0], 2), np.arange(0, k.shape[0], 2)] += kcr
    sc = 1.0 / np.sqrt(mdiag)
    w2_rail = np.max(np.linalg.eigvalsh(sc[:, None] * k * sc[None, :]))
    kv[vh.WHEEL_DOFS, vh.WHEEL_DOFS] += kcr
    sv = 1.0 / np.sqrt(mvd)
    w2_veh = np.max(np.linalg.eigvalsh(sv[:, None] * kv * sv[None, :]))
    w_max = math.sqrt(max(w2_rail, w2_veh))
    m_node = float(tp.density) * float(tp.area) * tp.fastener_spacing
    zeta = float(tp.fastener_damping) / (2.0 * m_node * w_max)
    return zhai_critical_omega_dt(round(zeta, 6)) / w_max
