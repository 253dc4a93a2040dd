"""The ``vtts forces`` config tables as typed :class:`~vtts_jax.config_schema.ConfigTable`
dataclasses: each key's default, unit and allowed range written once (a leaf: no JAX, nothing of
the model). ``[irregularity]`` is :class:`~vtts_jax.track.irregularity_config.IrregularityTable`.

The ranges of the physical quantities are a typo guard: one to two orders of magnitude around
metro values (docs/reliability.md). All keys are SI except ``speed_kmh`` / ``max_speed_kmh``.
Checks that involve other tables (the rail sized for the scenario's speed, the profile grid
against the band, the run's size) are in :func:`vtts_jax.track.config.resolve`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from vtts_jax.config import ConfigError
from vtts_jax.config_schema import ConfigTable, option
from vtts_jax.track.irregularity_config import IrregularityTable

#: Highest train speed accepted [km/h]: metro and suburban trains.
MAX_SPEED_KMH = 200.0
#: Longest simulated time accepted [s]: a train passage lasts seconds.
MAX_DURATION = 600.0


@dataclass(frozen=True)
class ScenarioTable(ConfigTable):
    """``[scenario]``: one passage (speed, AAR track class, irregularity seed)."""

    TABLE: ClassVar[str] = "scenario"
    speed_kmh: float = option(60.0, unit="km/h", lo=0.0, hi=MAX_SPEED_KMH, lo_open=True)
    #: AAR class of the paper's Table 1 (6: the smoothest)
    track_class: int = option(6, lo=1, hi=6)
    #: of the random phases of the irregularity profile
    seed: int = option(0, lo=0, hi=2**31 - 1)


@dataclass(frozen=True)
class TrainTable(ConfigTable):
    """``[train]``: identical cars coupled in one train."""

    TABLE: ClassVar[str] = "train"
    n_cars: int = option(6, lo=1, hi=100)


@dataclass(frozen=True)
class VehicleTable(ConfigTable):
    """``[vehicle]``: a type-B metro car, full-car values (the model halves masses and
    inertias). Masses, inertias, suspension: the paper's Table 2; primary values per axle box,
    secondary per bogie per side; the geometry not in Table 2: GB/T 7928-2003."""

    TABLE: ClassVar[str] = "vehicle"
    car_body_mass: float = option(39540.0, unit="kg", lo=1e3, hi=2e5)
    car_body_pitch_inertia: float = option(1328e3, unit="kg*m^2", lo=1e3, hi=1e8)
    bogie_mass: float = option(3520.0, unit="kg", lo=1e2, hi=2e4)
    bogie_pitch_inertia: float = option(1760.0, unit="kg*m^2", lo=1.0, hi=1e5)
    wheelset_mass: float = option(1539.0, unit="kg", lo=1e2, hi=1e4)
    primary_stiffness: float = option(1.7e6, unit="N/m", lo=1e4, hi=1e9)
    primary_damping: float = option(10e3, unit="N*s/m", lo=1.0, hi=1e7)
    secondary_stiffness: float = option(0.45e6, unit="N/m", lo=1e3, hi=1e8)
    secondary_damping: float = option(60e3, unit="N*s/m", lo=1.0, hi=1e7)
    bogie_centre_spacing: float = option(12.6, unit="m", lo=1.0, hi=50.0)
    fixed_wheelbase: float = option(2.2, unit="m", lo=0.5, hi=10.0)
    car_length: float = option(19.0, unit="m", lo=2.0, hi=60.0)
    wheel_radius: float = option(0.42, unit="m", lo=0.2, hi=0.75)

    def check(self, where: str) -> None:
        # both wheelsets of a bogie on their side of the car's centre, all wheels inside the car
        if self.fixed_wheelbase >= self.bogie_centre_spacing:
            raise ConfigError(
                f"config key '{where}.fixed_wheelbase' = {self.fixed_wheelbase!r} is out of "
                f"range: allowed (0, {where}.bogie_centre_spacing = "
                f"{self.bogie_centre_spacing!r})"
            )
        if self.bogie_centre_spacing + self.fixed_wheelbase >= self.car_length:
            raise ConfigError(
                f"config key '{where}.car_length' = {self.car_length!r} is out of range: must "
                "exceed bogie_centre_spacing + fixed_wheelbase (the wheels must lie inside the "
                "car)"
            )


@dataclass(frozen=True)
class TrackTable(ConfigTable):
    """``[track]``: one rail (60 kg/m, CHN60; steel of the paper's Table 4) on discrete
    fasteners (typical metro values, per fastener per rail)."""

    TABLE: ClassVar[str] = "track"
    youngs_modulus: float = option(210e9, unit="Pa", lo=1e9, hi=1e12)
    density: float = option(7830.0, unit="kg/m^3", lo=1e3, hi=2e4)
    area: float = option(7.745e-3, unit="m^2", lo=1e-4, hi=0.1)
    second_moment: float = option(3.217e-5, unit="m^4", lo=1e-7, hi=1e-3)
    fastener_stiffness: float = option(60e6, unit="N/m", lo=1e5, hi=1e10)
    fastener_damping: float = option(50e3, unit="N*s/m", lo=1.0, hi=1e7)
    fastener_spacing: float = option(0.6, unit="m", lo=0.1, hi=2.0)
    #: beam elements per fastener span
    elements_per_span: int = option(1, lo=1, hi=16)


@dataclass(frozen=True)
class ContactTable(ConfigTable):
    """``[contact]``: the wheel-rail contact law."""

    TABLE: ClassVar[str] = "contact"
    #: "linear": the paper's Eq. 9 (Kcr); "hertz": nonlinear, with loss of contact
    model: str = option("linear", choices=("linear", "hertz"))


#: ``simulation.rail_mass = "auto"``: what each method takes (the explicit method needs a
#: diagonal mass matrix).
AUTO_RAIL_MASS = {"newmark": "consistent", "zhai": "lumped"}


@dataclass(frozen=True)
class SimulationTable(ConfigTable):
    """``[simulation]``: the time integration, the rail's length and what is recorded."""

    TABLE: ClassVar[str] = "simulation"
    #: "newmark": implicit (beta = 1/4, gamma = 1/2, the paper's Eqs. 2-8); "zhai": explicit
    method: str = option("newmark", choices=("newmark", "zhai"))
    dt: float = option(5e-4, unit="s", positive=True)
    duration: float = option(10.0, unit="s", lo=0.0, hi=MAX_DURATION, lo_open=True)
    #: sampling interval of the recorded forces (a whole multiple of dt)
    output_interval: float = option(1e-3, unit="s", positive=True)
    #: rail beyond the train at the start and the end
    margin: float = option(30.0, unit="m", lo=1.0, hi=1000.0)
    #: the rail is sized for this speed (a batch shares one rail); 0: scenario.speed_kmh
    max_speed_kmh: float = option(0.0, unit="km/h", lo=0.0, hi=MAX_SPEED_KMH)
    #: the summary statistics use t >= stats_start (the start-up transient excluded)
    stats_start: float = option(1.0, unit="s", lo=0.0, hi="duration", hi_open=True)
    #: "auto": :data:`AUTO_RAIL_MASS` of the method
    rail_mass: str = option("auto", choices=("auto", "consistent", "lumped"))
    #: Khat^-1 (Newmark) is truncated to the band where |H_ij| / sqrt(H_ii H_jj) >= this
    inverse_tolerance: float = option(1e-8, lo=0.0, hi=1e-3, lo_open=True)
    #: Newton iterations per step for Hertz contact (Newmark)
    newton_iterations: int = option(4, lo=1, hi=50)
    #: "auto": Jacobi sweeps where the contact system is diagonally dominant enough
    contact_solver: str = option("auto", choices=("auto", "direct"))
    #: irregularity grid spacing
    profile_dx: float = option(0.05, unit="m", positive=True)
    gravity: float = option(9.81, unit="m/s^2", lo=1.0, hi=20.0)
    #: keep the fastener forces (the soil stages' input)
    record_fasteners: bool = option(True)
    precision: str = option("float32", choices=("float32", "float64"))

    def check(self, where: str) -> None:
        if self.method == "zhai" and self.rail_mass == "consistent":
            raise ConfigError(
                f"config key '{where}.rail_mass' = 'consistent' is not allowed with "
                f"{where}.method = 'zhai' (explicit: choose one of: lumped, auto)"
            )
        if self.dt > self.output_interval:
            raise ConfigError(
                f"config key '{where}.dt' = {self.dt!r} is out of range: allowed (0, "
                f"{where}.output_interval = {self.output_interval!r}]"
            )
        _multiple(f"{where}.output_interval", self.output_interval, f"{where}.dt", self.dt)
        _multiple(f"{where}.duration", self.duration, f"{where}.output_interval",
                  self.output_interval)

    @property
    def rail_mass_resolved(self) -> str:
        """``rail_mass`` with "auto" replaced by the method's (:data:`AUTO_RAIL_MASS`)."""
        return AUTO_RAIL_MASS[self.method] if self.rail_mass == "auto" else self.rail_mass


def _multiple(key: str, value: float, of_key: str, of: float) -> int:
    """``value / of`` if it is a whole number >= 1 (to 1e-6 relative), else a ConfigError."""
    n = value / of
    if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
        raise ConfigError(
            f"config key {key!r} = {value!r} must be a whole multiple of {of_key} = {of!r}"
        )
    return int(round(n))


#: The track tables, in the order of a resolved config.
TABLES: tuple[type[ConfigTable], ...] = (
    ScenarioTable, TrainTable, VehicleTable, TrackTable, ContactTable, IrregularityTable,
    SimulationTable,
)
