"""The ``[[layers]]`` and ``[materials.<name>]`` tables of a soil config as typed
:class:`~vtts_jax.config_schema.ConfigTable` entries, and the checks across entries.

:func:`parse_layers` and :func:`parse_material` give what
:func:`~vtts_jax.soil.mesh.config.parse_geometry` stores in its
:class:`~vtts_jax.soil.mesh.config.GeometrySpec`: the layers as (top [m], bottom [m], material)
tuples, contiguous from the surface to ``domain.depth``; a material as its four SI properties
(:data:`~vtts_jax.soil.fem.material_params.MATERIAL_KEYS`). Depths are positive metres below the
surface. Every error names the dotted key (``layers[2].top``, ``materials.clay.density``), the
value and the allowed range. Nothing here imports JAX.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from vtts_jax.config import ConfigError, check_keys, require_range
from vtts_jax.config_schema import ConfigTable, option, required
from vtts_jax.soil.fem.material_params import (
    MATERIAL_KEYS,
    PAPER_MATERIALS,
    e_nu_from_velocities,
)

_LAYER_MISSING = "keys: top, bottom, material; depths in m below the surface"


@dataclass(frozen=True)
class LayerTable(ConfigTable):
    """One ``[[layers]]`` entry (by default the paper's Table 3,
    :data:`~vtts_jax.soil.fem.material_params.PAPER_LAYERS`), parsed with
    ``bounds={"depth": domain.depth}``; :func:`parse_layers` checks that the layers are
    contiguous."""

    TABLE: ClassVar[str] = "layers"
    top: float = required(unit="m", lo=0.0, hi="depth", missing=_LAYER_MISSING,
                          doc="depth of the layer's top below the surface")
    bottom: float = required(unit="m", lo="top", hi="depth", lo_open=True,
                             missing=_LAYER_MISSING, doc="depth of its bottom")
    material: str = required(str, missing=_LAYER_MISSING, doc="a [materials.<name>] name")


@dataclass(frozen=True)
class MaterialEntryTable(ConfigTable):
    """One ``[materials.<name>]`` table; None: not given. A name of the paper's Tables 3-4
    (:data:`PAPER_MATERIALS`) takes the paper's values as defaults (:meth:`of`), a new name must
    give every property. (``p_wave_speed``, ``shear_wave_speed``) replace (``youngs_modulus``,
    ``poisson_ratio``); :meth:`properties` turns them into (E, nu)."""

    TABLE: ClassVar[str] = "materials"
    density: float | None = option(None, unit="kg/m^3", positive=True)
    youngs_modulus: float | None = option(None, unit="Pa", positive=True, doc="E")
    poisson_ratio: float | None = option(None, lo=0.0, hi=0.5, hi_open=True, doc="nu")
    damping_ratio: float | None = option(None, lo=0.0, hi=1.0, hi_open=True,
                                         doc="xi of the Rayleigh damping")
    p_wave_speed: float | None = option(None, unit="m/s", positive=True, doc="Cp")
    shear_wave_speed: float | None = option(None, unit="m/s", positive=True, doc="Cs")

    @classmethod
    def of(cls, name: str, user: Any) -> MaterialEntryTable:
        """The ``[materials.<name>]`` table ``user`` over the paper's values for ``name``."""
        where = f"materials.{name}"
        if not isinstance(user, Mapping):
            raise ConfigError(f"config key {where!r} must be a table, got {user!r}")
        check_keys(user, cls.options(), where)
        given_v = [k for k in ("p_wave_speed", "shear_wave_speed") if k in user]
        given_e = [k for k in ("youngs_modulus", "poisson_ratio") if k in user]
        if given_v and given_e:
            raise ConfigError(
                f"config table [{where}] gives both {given_e} and {given_v}: give either "
                "youngs_modulus and poisson_ratio, or p_wave_speed and shear_wave_speed"
            )
        if given_v and len(given_v) != 2:
            raise ConfigError(
                f"config table [{where}] gives {given_v[0]} alone: p_wave_speed and "
                "shear_wave_speed go together"
            )
        base = dict(PAPER_MATERIALS.get(name, {}))
        if given_v:
            # the paper's (E, nu) would contradict the velocities
            base.pop("youngs_modulus", None)
            base.pop("poisson_ratio", None)
        base.update(user)
        need = ("density", *(given_v or ("youngs_modulus", "poisson_ratio")), "damping_ratio")
        for key in need:
            if key not in base:
                raise ConfigError(
                    f"config key '{where}.{key}' is missing: a new material needs density, "
                    "youngs_modulus and poisson_ratio (or p_wave_speed and shear_wave_speed) "
                    "and damping_ratio"
                )
        return cls.parse(base, where)

    def check(self, where: str) -> None:
        if self.p_wave_speed is not None and self.shear_wave_speed is not None:
            # nu in [0, 0.5) <=> cp >= sqrt(2) cs
            require_range(f"{where}.p_wave_speed", self.p_wave_speed,
                          math.sqrt(2.0) * self.shear_wave_speed, None)

    def properties(self) -> dict[str, float]:
        """density [kg/m^3], youngs_modulus [Pa], poisson_ratio, damping_ratio (the
        :data:`MATERIAL_KEYS`, what the spec stores and config.resolved.json writes)."""
        out = {k: getattr(self, k) for k in MATERIAL_KEYS}
        if self.p_wave_speed is not None:
            out["youngs_modulus"], out["poisson_ratio"] = e_nu_from_velocities(
                self.p_wave_speed, self.shear_wave_speed, self.density)
        return out


def parse_material(name: str, user: Any) -> dict[str, float]:
    """The four SI properties of ``[materials.<name>]`` (see :class:`MaterialEntryTable`)."""
    return MaterialEntryTable.of(name, user).properties()


def parse_layers(raw: Any, depth: float) -> tuple[tuple[float, float, str], ...]:
    """The ``[[layers]]`` array as (top [m], bottom [m], material) tuples, contiguous from the
    surface to ``depth`` [m] (domain.depth) within 1e-9 of it; each top is the previous bottom
    and the last bottom is ``depth`` exactly, so no rounding drift reaches the mesh."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            f"config key 'layers' must be a non-empty array of tables [[layers]], got {raw!r}"
        )
    out = []
    tol = 1e-9 * max(depth, 1.0)
    prev_bottom = 0.0
    for i, user in enumerate(raw):
        where = f"layers[{i}]"
        layer = LayerTable.parse(user, where, bounds={"depth": depth})
        if abs(layer.top - prev_bottom) > tol:
            what = "the surface (0 m)" if i == 0 else f"layers[{i - 1}].bottom = {prev_bottom:g}"
            raise ConfigError(
                f"config key '{where}.top' = {user['top']!r} leaves a gap or overlap: layers "
                f"must be contiguous from 0 to domain.depth = {depth:g} m, so it must equal {what}"
            )
        out.append((prev_bottom, layer.bottom, layer.material))
        prev_bottom = layer.bottom
    if abs(prev_bottom - depth) > tol:
        raise ConfigError(
            f"config key 'layers[{len(raw) - 1}].bottom' = {raw[-1]['bottom']!r}: the layers "
            f"do not cover the depth; the last layer must end at domain.depth = {depth:g} m"
        )
    out[-1] = (out[-1][0], depth, out[-1][2])
    return tuple(out)
