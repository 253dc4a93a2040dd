"""Parameter pytrees of the vehicle-track model (SI units) and their defaults.

Leaves (masses, inertias, stiffnesses, dampings, rail properties) are differentiable; geometry
and numerical settings that fix array shapes are static fields.

Defaults and where they come from (see docs/track.md for the full statement):

- Vehicle masses, inertias, suspension: the paper's Table 2 (full-car values; the half-car model
  halves masses and inertias). Primary vertical stiffness/damping: per axle box (= per wheel on
  this rail). Secondary vertical stiffness/damping: per bogie per side.
- Geometry not in Table 2 (type-B metro car: car length 19 m, bogie centre spacing 12.6 m,
  840 mm wheels): GB/T 7928-2003 (Chinese metro vehicle specification) as commonly quoted.
- Rail: 60 kg/m (CHN60, GB 2585-2007): I = 3.217e-5 m^4, A = 7.745e-3 m^2; steel of Table 4.
- Fasteners: 0.6 m spacing, 60 MN/m and 50 kN*s/m per fastener per rail: typical metro values
  (not published in the paper).

The values are written once, in the config tables (:mod:`vtts_jax.track.tables`, JAX-free); the
pytrees' defaults here are what an empty config resolves to (:func:`vtts_jax.track.config.resolve`).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp

from vtts_jax.track.config import resolve
from vtts_jax.track.irregularity import IrregularityParams

# the resolved defaults, not the tables' raw ones: Settings holds rail_mass and max_speed with
# "auto" and max_speed_kmh = 0 resolved (the Newmark method's consistent mass, the scenario's
# speed), as build_model fills them
_DEFAULT = resolve()
_VEHICLE, _TRACK, _SIM = _DEFAULT["vehicle"], _DEFAULT["track"], _DEFAULT["simulation"]


class VehicleParams(eqx.Module):
    """Type-B metro car (Table 2 values are full-car; the model uses half of each mass).

    Attributes:
        car_body_mass: full car body mass [kg]. car_body_pitch_inertia [kg*m^2].
        bogie_mass: one bogie [kg]. bogie_pitch_inertia [kg*m^2].
        wheelset_mass: one wheelset [kg].
        primary_stiffness: primary vertical stiffness per axle box [N/m].
        primary_damping: primary vertical damping per axle box [N*s/m].
        secondary_stiffness: secondary vertical stiffness per bogie per side [N/m].
        secondary_damping: secondary vertical damping per bogie per side [N*s/m].
        bogie_centre_spacing, fixed_wheelbase, car_length, wheel_radius [m] (static).
    """

    car_body_mass: Any = _VEHICLE["car_body_mass"]
    car_body_pitch_inertia: Any = _VEHICLE["car_body_pitch_inertia"]
    bogie_mass: Any = _VEHICLE["bogie_mass"]
    bogie_pitch_inertia: Any = _VEHICLE["bogie_pitch_inertia"]
    wheelset_mass: Any = _VEHICLE["wheelset_mass"]
    primary_stiffness: Any = _VEHICLE["primary_stiffness"]
    primary_damping: Any = _VEHICLE["primary_damping"]
    secondary_stiffness: Any = _VEHICLE["secondary_stiffness"]
    secondary_damping: Any = _VEHICLE["secondary_damping"]
    bogie_centre_spacing: float = eqx.field(static=True, default=_VEHICLE["bogie_centre_spacing"])
    fixed_wheelbase: float = eqx.field(static=True, default=_VEHICLE["fixed_wheelbase"])
    car_length: float = eqx.field(static=True, default=_VEHICLE["car_length"])
    wheel_radius: float = eqx.field(static=True, default=_VEHICLE["wheel_radius"])


class TrackParams(eqx.Module):
    """Rail and fasteners (one rail).

    Attributes:
        youngs_modulus [Pa], density [kg/m^3] (Table 4), area [m^2], second_moment [m^4]
        (60 kg/m rail), fastener_stiffness [N/m] and fastener_damping [N*s/m] per fastener;
        fastener_spacing [m] and elements_per_span (beam elements per fastener span) static.
    """

    youngs_modulus: Any = _TRACK["youngs_modulus"]
    density: Any = _TRACK["density"]
    area: Any = _TRACK["area"]
    second_moment: Any = _TRACK["second_moment"]
    fastener_stiffness: Any = _TRACK["fastener_stiffness"]
    fastener_damping: Any = _TRACK["fastener_damping"]
    fastener_spacing: float = eqx.field(static=True, default=_TRACK["fastener_spacing"])
    elements_per_span: int = eqx.field(static=True, default=_TRACK["elements_per_span"])


class Settings(eqx.Module):
    """Static numerical settings (they fix shapes and the compiled program).

    Attributes:
        n_cars: cars in the train. dt: time step [s]. duration: simulated time [s].
        output_interval: sampling interval of the recorded forces [s] (a multiple of dt).
        method: 'newmark' (beta=1/4, gamma=1/2, the paper's Eqs. 2-8) or 'zhai' (explicit).
        contact: 'linear' (Eq. 9, Kcr) or 'hertz' (nonlinear, loss of contact).
        rail_mass: 'consistent' or 'lumped' (HRZ); 'zhai' needs 'lumped'.
        margin: rail beyond the train at start and end [m]. max_speed: the rail is sized for
        this speed [m/s] (a batch shares one rail). stats_start: the summary statistics use
        t >= stats_start [s] (start-up transient excluded). gravity [m/s^2].
        inverse_halfband: half bandwidth [dofs] of the truncated Khat^-1 (Newmark).
        static_patch_nodes: half width [nodes] of the patch for the initial static deflection.
        newton_iterations: Newton iterations per step for Hertz contact (Newmark).
        jacobi_iterations: Jacobi sweeps for the linear contact system (0: direct solve); set
        by the build from the measured diagonal dominance.
        profile_dx: irregularity grid spacing [m]. record_fasteners: keep fastener forces.
    """

    n_cars: int = eqx.field(static=True, default=_DEFAULT["train"]["n_cars"])
    dt: float = eqx.field(static=True, default=_SIM["dt"])
    duration: float = eqx.field(static=True, default=_SIM["duration"])
    output_interval: float = eqx.field(static=True, default=_SIM["output_interval"])
    method: str = eqx.field(static=True, default=_SIM["method"])
    contact: str = eqx.field(static=True, default=_DEFAULT["contact"]["model"])
    rail_mass: str = eqx.field(static=True, default=_SIM["rail_mass"])
    margin: float = eqx.field(static=True, default=_SIM["margin"])
    max_speed: float = eqx.field(static=True, default=_SIM["max_speed_kmh"] / 3.6)
    stats_start: float = eqx.field(static=True, default=_SIM["stats_start"])
    gravity: float = eqx.field(static=True, default=_SIM["gravity"])
    inverse_halfband: int = eqx.field(static=True, default=0)
    static_patch_nodes: int = eqx.field(static=True, default=0)
    newton_iterations: int = eqx.field(static=True, default=_SIM["newton_iterations"])
    jacobi_iterations: int = eqx.field(static=True, default=0)
    profile_dx: float = eqx.field(static=True, default=_SIM["profile_dx"])
    record_fasteners: bool = eqx.field(static=True, default=_SIM["record_fasteners"])


class TrackModel(eqx.Module):
    """Everything the vehicle-track simulation needs; build with
    :func:`vtts_jax.track.config.build_model` (checks values and fills the derived settings)."""

    vehicle: VehicleParams
    track: TrackParams
    irregularity: IrregularityParams
    settings: Settings

    def astype(self, dtype) -> TrackModel:
        """The same model with every float leaf as a jnp array of ``dtype``."""
        import jax

        def conv(x):
            if isinstance(x, float | int) and not isinstance(x, bool):
                return jnp.asarray(x, dtype)
            if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating):
                return jnp.asarray(x, dtype)
            return x

        params, static = eqx.partition(self, eqx.is_array_like)
        return eqx.combine(jax.tree_util.tree_map(conv, params), static)
