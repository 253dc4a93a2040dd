"""The vehicle-track model built from a resolved ``vtts forces`` config
(:func:`vtts_jax.track.config.resolve`): the derived settings (the Newmark inverse's band, the
static patch), the explicit method's stability limit and the contact solver's iteration count
checked or chosen here, and what ``config.resolved.json`` records of them."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp

from vtts_jax.config import ConfigError
from vtts_jax.track import irregularity as irr
from vtts_jax.track import rail as rl
from vtts_jax.track.checks import explicit_dt_limit
from vtts_jax.track.config import resolve
from vtts_jax.track.integrate import newmark_constants
from vtts_jax.track.params import Settings, TrackModel, TrackParams, VehicleParams
from vtts_jax.track.simulate import jacobi_contraction, rail_length_needed


def build_model(cfg: dict[str, Any], *, check_stability: bool = True) -> TrackModel:
    """The :class:`TrackModel` of a resolved config (:func:`~vtts_jax.track.config.resolve`),
    with the derived settings (Khat^-1 band width, static patch width) computed here and the
    explicit limit checked."""
    ve, tk, si, tr = cfg["vehicle"], cfg["track"], cfg["simulation"], cfg["train"]
    vp = VehicleParams(**{k: float(v) for k, v in ve.items()})
    tp = TrackParams(**{k: (int(v) if k == "elements_per_span" else float(v))
                        for k, v in tk.items()})
    ip = irr.IrregularityParams(**{k: float(v) for k, v in cfg["irregularity"].items()})
    ei = tk["youngs_modulus"] * tk["second_moment"]
    m = tk["density"] * tk["area"]
    kpl = tk["fastener_stiffness"] / tk["fastener_spacing"]
    lam = (kpl / (4.0 * ei)) ** 0.25
    le = tk["fastener_spacing"] / tk["elements_per_span"]
    # static influence decays like exp(-lambda x): 30/lambda gives < 1e-13
    static_nodes = int(math.ceil(30.0 / lam / le))
    wd = 0
    if si["method"] == "newmark":
        a = newmark_constants(si["dt"])
        wd = rl.choose_inverse_halfband(
            ei, m, tk["fastener_stiffness"], tk["fastener_damping"], tk["fastener_spacing"],
            tk["elements_per_span"], a[0], a[1], si["rail_mass"] == "lumped",
            si["inverse_tolerance"],
        )
    settings = Settings(
        n_cars=tr["n_cars"], dt=si["dt"], duration=si["duration"],
        output_interval=si["output_interval"], method=si["method"],
        contact=cfg["contact"]["model"], rail_mass=si["rail_mass"], margin=si["margin"],
        max_speed=si["max_speed_kmh"] / 3.6, stats_start=si["stats_start"],
        gravity=si["gravity"], inverse_halfband=wd, static_patch_nodes=static_nodes,
        newton_iterations=si["newton_iterations"], profile_dx=si["profile_dx"],
        record_fasteners=si["record_fasteners"],
    )
    model = TrackModel(vp, tp, ip, settings)
    length = rail_length_needed(model)
    if length < cfg["irregularity"]["wavelength_max"]:
        raise ConfigError(
            f"config key 'irregularity.wavelength_max' = {cfg['irregularity']['wavelength_max']!r}"
            f" is out of range: allowed (irregularity.wavelength_min, {length:g}] (the rail "
            "length; lengthen simulation.margin or shorten the band)"
        )
    if si["method"] == "zhai" and check_stability:
        lim = explicit_dt_limit(model)
        if si["dt"] > lim:
            raise ConfigError(
                f"config key 'simulation.dt' = {si['dt']!r} is out of range for the explicit "
                f"method: allowed (0, {lim:.4g}] (stability limit of the assembled system)"
            )
    if si["method"] == "newmark" and si["contact_solver"] == "auto":
        rho = jacobi_contraction(model.astype(jnp.float32))
        if rho < 0.1:
            # error after n sweeps ~ rho^(n+1); aim at 1e-13, plus one sweep of margin
            n_it = int(math.ceil(math.log(1e-13) / math.log(max(rho, 1e-30)))) + 1
            model = dataclasses.replace(model, settings=dataclasses.replace(
                model.settings, jacobi_iterations=max(n_it, 2)))
    dtype = jnp.float64 if si["precision"] == "float64" else jnp.float32
    return model.astype(dtype)


def load(path) -> tuple[dict[str, Any], TrackModel]:
    """Read, resolve and build from a TOML file."""
    from vtts_jax.config import load_toml

    cfg = resolve(load_toml(path))
    return cfg, build_model(cfg)


def resolved_si(cfg: dict[str, Any], model: TrackModel) -> dict[str, Any]:
    """config.resolved.json content: the resolved config plus the derived values used."""
    import vtts_jax.track.contact as ct
    import vtts_jax.track.vehicle as vh

    out = {k: dict(v) for k, v in cfg.items()}
    p0 = float(vh.static_wheel_load(model.vehicle, model.settings.gravity))
    out["derived"] = {
        "static_wheel_load": p0,
        "contact_stiffness_linear": float(ct.linear_stiffness(model.vehicle.wheel_radius, p0)),
        "hertz_coefficient": float(ct.hertz_coefficient(model.vehicle.wheel_radius)),
        "inverse_halfband_dofs": model.settings.inverse_halfband,
        "static_patch_nodes": model.settings.static_patch_nodes,
        "max_speed": model.settings.max_speed,
        "speed": cfg["scenario"]["speed_kmh"] / 3.6,
    }
    return out


__all__ = ["build_model", "load", "resolved_si"]
