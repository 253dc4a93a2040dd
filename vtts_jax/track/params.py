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
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp

from vtts_jax.track.irregularity import IrregularityParams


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

    car_body_mass: Any = 39540.0
    car_body_pitch_inertia: Any = 1328e3
    bogie_mass: Any = 3520.0
    bogie_pitch_inertia: Any = 1760.0
    wheelset_mass: Any = 1539.0
    primary_stiffness: Any = 1.7e6
    primary_damping: Any = 10e3
    secondary_stiffness: Any = 0.45e6
    secondary_damping: Any = 60e3
    bogie_centre_spacing: float = eqx.field(static=True, default=12.6)
    fixed_wheelbase: float = eqx.field(static=True, default=2.2)
    car_length: float = eqx.field(static=True, default=19.0)
    wheel_radius: float = eqx.field(static=True, default=0.42)


class TrackParams(eqx.Module):
    """Rail and fasteners (one rail).

    Attributes:
        youngs_modulus [Pa], density [kg/m^3] (Table 4), area [m^2], second_moment [m^4]
        (60 kg/m rail), fastener_stiffness [N/m] and fastener_damping [N*s/m] per fastener;
        fastener_spacing [m] and elements_per_span (beam elements per fastener span) static.
    """

    youngs_modulus: Any = 210e9
    density: Any = 7830.0
    area: Any = 7.745e-3
    second_moment: Any = 3.217e-5
    fastener_stiffness: Any = 60e6
    fastener_damping: Any = 50e3
    fastener_spacing: float = eqx.field(static=True, default=0.6)
    elements_per_span: int = eqx.field(static=True, default=1)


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

    n_cars: int = eqx.field(static=True, default=6)
    dt: float = eqx.field(static=True, default=5e-4)
    duration: float = eqx.field(static=True, default=10.0)
    output_interval: float = eqx.field(static=True, default=1e-3)
    method: str = eqx.field(static=True, default="newmark")
    contact: str = eqx.field(static=True, default="linear")
    rail_mass: str = eqx.field(static=True, default="consistent")
    margin: float = eqx.field(static=True, default=30.0)
    max_speed: float = eqx.field(static=True, default=80.0 / 3.6)
    stats_start: float = eqx.field(static=True, default=1.0)
    gravity: float = eqx.field(static=True, default=9.81)
    inverse_halfband: int = eqx.field(static=True, default=0)
    static_patch_nodes: int = eqx.field(static=True, default=0)
    newton_iterations: int = eqx.field(static=True, default=4)
    jacobi_iterations: int = eqx.field(static=True, default=0)
    profile_dx: float = eqx.field(static=True, default=0.05)
    record_fasteners: bool = eqx.field(static=True, default=True)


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
