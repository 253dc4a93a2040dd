"""Geometry tables of a soil config: parsing, defaults and validation.

The geometry of a soil model lives in the TOML tables ``[domain]``, ``[mesh]``, ``[tunnel]``,
``[[layers]]`` and ``[materials.<name>]`` (:data:`GEOMETRY_TABLES`). :func:`parse_geometry` fills
defaults (the paper's model: Liang et al. 2026, Section 2.2, Tables 3 and 4), refuses unknown keys
and out-of-range values with a :class:`~vtts_jax.config.ConfigError` naming the key, the value and
the allowed range, and returns a :class:`GeometrySpec`. Nothing here touches JAX, so a bad input
is refused before anything is traced or compiled. The entries of ``[[layers]]`` and
``[materials.<name>]`` are typed tables in :mod:`vtts_jax.soil.mesh.tables`; which material
names exist and which the model uses is decided here.

Of ``[absorbing]`` (owned by the solver) only ``thickness`` [m] is read, for the checks that the
layer is thinner than the model and that the tunnel lies outside it.

Coordinates: x along the track in [x_min, x_min + length_x], y across in [-width_y/2, width_y/2]
(half model: [0, width_y/2], the plane y = 0 a symmetry plane), z up with the surface at z = 0
and the bottom at z = -depth. Depths in the config (layer ``top``/``bottom``, tunnel
``centre_depth``) are positive numbers of metres below the surface.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from vtts_jax.config import ConfigError, require_range
from vtts_jax.config_schema import ConfigTable, option
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.material_params import (
    PAPER_LAYERS,
    PAPER_MATERIALS,
    wave_speeds_from_dict,
)
from vtts_jax.soil.mesh.quad import edge_lengths
from vtts_jax.soil.mesh.section_file import UserSection, read_section
from vtts_jax.soil.mesh.tables import parse_layers, parse_material

if TYPE_CHECKING:
    from vtts_jax.soil.fem.materials import MaterialTable

#: The config tables that describe the geometry (the solver owns all other tables).
GEOMETRY_TABLES: tuple[str, ...] = ("domain", "mesh", "tunnel", "layers", "materials")

def _any(key: str, value: Any) -> Any:
    return value


def _str_map(key: str, value: Any) -> dict[str, str]:
    value = {} if value is None else value
    if not isinstance(value, Mapping):
        raise ConfigError(f"config key {key!r} must be a table "
                          f"{{\"<id>\" = \"<material>\"}}, got {value!r}")
    return {str(k): _require_str(f"{key}.{k}", v) for k, v in value.items()}


@dataclass(frozen=True)
class DomainTable(ConfigTable):
    """``[domain]``: the model box (paper: 100 x 100 x 70 m)."""

    TABLE: ClassVar[str] = "domain"
    kind: str = option("tunnel", choices=("tunnel", "halfspace"))
    length_x: float = option(100.0, unit="m", positive=True, doc="along the track")
    width_y: float = option(100.0, unit="m", positive=True,
                            doc="across, full width even for a half model")
    depth: float = option(70.0, unit="m", positive=True)
    half_model: bool = option(False, doc="mesh only y >= 0 (symmetry plane y = 0)")
    x_min: float = option(0.0, unit="m", doc="x of the first node plane")


@dataclass(frozen=True)
class MeshTable(ConfigTable):
    """``[mesh]``: element size, size rule, lining, a user section (docs/soil_mesh.md)."""

    TABLE: ClassVar[str] = "mesh"
    element_size: float = option(1.0, unit="m", parse=_any,
                                 doc="background size in y, z and the x spacing (paper: 1 m); "
                                     "checked against the domain: (0, min(length_x, "
                                     "width_y / 2, depth)]")
    fmax_hz: float = option(40.0, unit="Hz", positive=True,
                            doc="highest frequency of interest for the size rule")
    # elements through the lining thickness: one incompatible-mode element bends like three
    # (ring check within 0.2 %; paper case a_z within 0.2 %; docs/verification_lining.md) at
    # 1.9x the step
    lining_elements: int = option(1, lo=1, hi=32)
    order: int = option(1, lo=1, hi=6,
                        doc="element order N: 1 = hex8 (the paper's element), 2..6 = GLL "
                            "spectral elements on the same section (docs/soil_sem.md)")
    section_file: str = option("", doc="a meshio-readable 2D quad section replacing the "
                                       "built-in one")
    section_material_data: str = option("", doc='cell-data name of the material ids ("": auto)')
    section_materials: Mapping | None = option(None, parse=_str_map,
                                               doc='{"<id>" = "<material name>"} of the file')
    rule_material: str = option("", doc='material the size rule is enforced for ("": the '
                                        "tunnel's layer)")


@dataclass(frozen=True)
class TunnelTable(ConfigTable):
    """``[tunnel]`` defaults (paper Section 4: H = 13 m, radii 2.7 / 3.0 m); the ranges depend
    on the domain and the absorbing layer and are checked by ``_parse_tunnel``."""

    TABLE: ClassVar[str] = "tunnel"
    centre_depth: float = option(13.0, unit="m", parse=_any, doc="H, depth of the centre")
    centre_y: Any = option(0.0, unit="m", parse=_any,
                           doc="y of the centre, or a list of them (twin tunnels)")
    inner_radius: float = option(2.7, unit="m", parse=_any, doc="paper: 2.7 m")
    outer_radius: float = option(3.0, unit="m", parse=_any, doc="paper: 3.0 m (0.3 m lining)")
    # an assumption (typical single-track metro invert, 0.8 m of base at the centre line), see
    # docs/soil_mesh.md
    base_top_below_centre: float = option(1.9, unit="m", parse=_any,
                                          doc="depth of the base's top (track level) below "
                                              "the centre")
    lining_material: str = option("lining")
    base_material: str = option("base", doc='"": no base (a bare lining ring)')


@dataclass(frozen=True, eq=False)
class GeometrySpec:
    """Validated geometry of a soil model (plain Python values, SI units).

    ``domain``, ``mesh``, ``tunnel`` are the filled tables; ``layers`` is a tuple of
    (top_depth [m], bottom_depth [m], material name); ``materials`` maps each *used* material
    name to its four SI properties, in material-id order. ``rule_material`` is the material the
    Section 2.3 size rule is enforced for (others only warn).
    """

    domain: dict[str, Any]
    mesh: dict[str, Any]
    tunnel: dict[str, Any] | None
    layers: tuple[tuple[float, float, str], ...]
    materials: dict[str, dict[str, float]]
    absorbing_thickness: float
    rule_material: str
    lining_material: str = "lining"
    base_material: str = "base"
    section: UserSection | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def kind(self) -> str:
        return self.domain["kind"]

    @property
    def material_names(self) -> tuple[str, ...]:
        return tuple(self.materials)

    @property
    def y_range(self) -> tuple[float, float]:
        """(y_min, y_max) of the model [m]."""
        if self.section is not None:
            y = self.section.nodes[:, 0]
            return float(y.min()), float(y.max())
        half = self.domain["width_y"] / 2.0
        return (0.0 if self.domain["half_model"] else -half), half

    @property
    def x_range(self) -> tuple[float, float]:
        """(x_min, x_max) of the model [m]."""
        return self.domain["x_min"], self.domain["x_min"] + self.domain["length_x"]

    @property
    def z_range(self) -> tuple[float, float]:
        """(z_min, z_max) = (-depth, 0) of the model [m]."""
        return -self.domain["depth"], 0.0

    def material_table(self, dtype: Any = None) -> MaterialTable:
        """The used materials as a :class:`MaterialTable` (ids in ``material_names`` order)."""
        from vtts_jax.soil.fem.materials import MaterialTable

        return MaterialTable.from_dicts(self.materials, dtype=dtype)

    def size_limit(self, name: str) -> float:
        """The element-size limit [m] for material ``name`` at this mesh's order
        (:func:`element_size_limit`)."""
        return element_size_limit(self.materials[name], self.mesh["fmax_hz"],
                                  self.mesh.get("order", 1))


#: Points per shear wavelength of the size rule by element order (the element size limit is
#: ``N Cs / (G_N fmax)``). N = 1: the paper's six elements (Section 2.3, its Refs. [27, 28]).
#: N >= 2: the fewest GLL points per wavelength whose plane S wave keeps its phase within 5
#: degrees over 30 wavelengths in space (benchmarks/sem_dispersion.py,
#: benchmarks/results/sem_dispersion.json and sem_dispersion_n5_n6.json; docs/soil_sem.md,
#: "Points per wavelength"), and never fewer than N (one element per wavelength): only
#: propagation along an element axis was measured (N = 6 met the target at G = 5, 0.83
#: elements per wavelength).
POINTS_PER_WAVELENGTH = {1: 6.0, 2: 12.0, 3: 8.0, 4: 6.0, 5: 6.0, 6: 6.0}


def element_size_limit(material: Mapping[str, Any], fmax_hz: float, order: int = 1) -> float:
    """The element-size limit [m]: ``N Cs / (G_N fmax)`` with G_N
    :data:`POINTS_PER_WAVELENGTH` (order 1: Section 2.3's Cs / (6 fmax))."""
    n = int(order)
    return n * wave_speeds_from_dict(material)[1] / (POINTS_PER_WAVELENGTH[n] * fmax_hz)


def size_rule_text(order: int = 1) -> str:
    """The size rule in words, for messages and reports."""
    n = int(order)
    if n == 1:
        return "dx < Cs/(6 fmax) (paper Section 2.3)"
    return (f"dx < {n} Cs/({POINTS_PER_WAVELENGTH[n]:g} fmax) (order {n}: "
            f"{POINTS_PER_WAVELENGTH[n]:g} GLL points per shear wavelength, docs/soil_sem.md)")


def longest_edges_by_material(section, n_materials: int) -> list[float]:
    """The longest edge [m] of a user section's cells of each material id 0..n-1 (0 where a
    material has no cell)."""
    edge = edge_lengths(section.nodes[section.quads]).max(axis=1)
    return [float(edge[section.material == i].max(initial=0.0)) for i in range(n_materials)]


# ---------------------------------------------------------------------------------------------
def _require_str(key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"config key {key!r} must be a string, got {value!r}")
    return value


def _tunnel_layer(layers: tuple[tuple[float, float, str], ...], depth_m: float) -> str:
    for top, bottom, name in layers:
        if top <= depth_m < bottom:
            return name
    return layers[-1][2]


def parse_geometry(cfg: Mapping[str, Any], base_dir: str | Path | None = None) -> GeometrySpec:
    """Validate and fill the geometry tables of ``cfg`` (a loaded TOML dict).

    ``base_dir`` resolves a relative ``[mesh] section_file`` (pass the config file's folder);
    without it the path is taken relative to the working directory. Raises ConfigError naming the
    key, the value and the allowed range on any bad input.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"config must be a table, got {type(cfg).__name__}")
    notes: list[str] = []
    domain = DomainTable.parse(cfg.get("domain")).resolved()
    mesh = MeshTable.parse(cfg.get("mesh")).resolved()
    tunnel = TunnelTable.parse(cfg.get("tunnel")).resolved()
    kind, length, width = domain["kind"], domain["length_x"], domain["width_y"]
    depth, half = domain["depth"], domain["half_model"]

    h = require_range("mesh.element_size", mesh["element_size"], 0.0,
                      min(length, width / 2.0, depth), lo_open=True)
    fmax, n_lining, order = mesh["fmax_hz"], mesh["lining_elements"], mesh["order"]
    section_file, cell_data = mesh["section_file"], mesh["section_material_data"]
    sec_map, rule_material = mesh["section_materials"], mesh["rule_material"]

    absorbing = cfg.get("absorbing", {})
    if not isinstance(absorbing, Mapping):
        raise ConfigError(f"config key 'absorbing' must be a table, got {absorbing!r}")
    t_abs_max = min(width / 2.0, depth, length / 2.0)
    t_abs = require_range("absorbing.thickness",
                          absorbing.get("thickness", AbsorbingSpec.defaults()["thickness"]),
                          0.0, t_abs_max, hi_open=True)

    # materials: paper defaults, overridden / extended by the user
    raw_mats = cfg.get("materials", {})
    if not isinstance(raw_mats, Mapping):
        raise ConfigError(f"config key 'materials' must be a table of tables, got {raw_mats!r}")
    available: dict[str, Mapping[str, Any]] = {k: {} for k in PAPER_MATERIALS}
    available.update(raw_mats)

    def material(name: str, key: str) -> dict[str, float]:
        if name not in available:
            raise ConfigError(
                f"config key {key!r} = {name!r} names no material; defined materials are: "
                f"{', '.join(sorted(available))} (add a [materials.{name}] table)"
            )
        return parse_material(name, available[name])

    # every material table the user gave is validated, used or not (typos surface early)
    for name in raw_mats:
        parse_material(name, raw_mats[name])

    section = None
    used: dict[str, dict[str, float]] = {}
    if section_file:
        section = read_section(section_file, base_dir, cell_data, sec_map, half)
        for mid, name in section.id_to_name.items():
            used[name] = material(name, f"mesh.section_materials.{mid}")
        names = list(dict.fromkeys(section.id_to_name[k] for k in section.id_to_name))
        used = {n: used[n] for n in names}
        # material indices follow the order of `used`
        lookup = {mid: names.index(n) for mid, n in section.id_to_name.items()}
        mat = np.array([lookup[str(int(m))] for m in section.material], dtype=int)
        section = UserSection(section.path, section.nodes, section.quads, mat, section.id_to_name)
        y = section.nodes[:, 0]
        z = section.nodes[:, 1]
        domain["width_y"] = float(2 * y.max()) if half else float(y.max() - y.min())
        domain["depth"] = float(-z.min())
        layers: tuple[tuple[float, float, str], ...] = ()
        notes.append("section from file: [domain] width_y/depth are the file's extents and "
                     "[[layers]] and the [tunnel] geometry are not used")
        tunnel_out = None
        t_abs_max = min(domain["width_y"] / 2.0, domain["depth"], length / 2.0)
        require_range("absorbing.thickness", t_abs, 0.0, t_abs_max, hi_open=True)
        if not rule_material:
            soils = [n for n in used if n not in (tunnel["lining_material"],
                                                    tunnel["base_material"])] or list(used)
            rule_material = min(soils, key=lambda n: wave_speeds_from_dict(used[n])[1])
    else:
        raw_layers = cfg["layers"] if "layers" in cfg else [
            dict(top=t, bottom=b, material=m) for t, b, m in PAPER_LAYERS
        ]
        layers = parse_layers(raw_layers, depth)
        for i, (_, _, name) in enumerate(layers):
            used.setdefault(name, material(name, f"layers[{i}].material"))
        tunnel_out = None
        if kind == "halfspace" and cfg.get("tunnel"):
            notes.append("domain.kind = 'halfspace': the [tunnel] table is not used")
        if kind == "tunnel":
            tunnel_out = _parse_tunnel(tunnel, domain, t_abs, h)
            if tunnel_out["lining_material"] == tunnel_out["base_material"]:
                # the node sets "track" and "lining_inner" are found by material
                raise ConfigError(
                    f"config key 'tunnel.base_material' = {tunnel_out['base_material']!r} is "
                    "the lining's material too; give the base its own material (it may have the "
                    "same properties), or \"\" for a tunnel without a base"
                )
            for key in ("lining_material", "base_material"):
                name = tunnel_out[key]
                if key == "base_material" and name == "":
                    notes.append("tunnel without a concrete base: 'track' is the invert line "
                                 "of the lining")
                    continue
                if any(name == n for _, _, n in layers):
                    raise ConfigError(
                        f"config key 'tunnel.{key}' = {name!r} is also a soil layer's material; "
                        "the tunnel's materials must be distinct from the layers'"
                    )
                used.setdefault(name, material(name, f"tunnel.{key}"))
        if not rule_material:
            if kind == "tunnel":
                rule_material = _tunnel_layer(layers, tunnel_out["centre_depth"])
            else:
                rule_material = min((n for _, _, n in layers),
                                    key=lambda n: wave_speeds_from_dict(used[n])[1])
    if rule_material not in used:
        raise ConfigError(
            f"config key 'mesh.rule_material' = {rule_material!r} is not a material of this "
            f"model; choose one of: {', '.join(used)}"
        )

    # The size rule (Section 2.3's dx < Cs / (6 fmax) at order 1) for the governing layer
    # (error), others warn.
    # The built-in sections have no edge longer than element_size; a file's own edges count too.
    file_size: dict[str, float] = {}
    if section is not None:
        edge = longest_edges_by_material(section, len(used))
        file_size = {name: edge[i] for i, name in enumerate(used)}
    for name in used:
        limit = element_size_limit(used[name], fmax, order)
        size = max(h, file_size.get(name, 0.0))
        if size < limit:
            continue
        cs = wave_speeds_from_dict(used[name])[1]
        what = (f"config key 'mesh.element_size' = {mesh['element_size']!r}" if size == h else
                f"config key 'mesh.section_file' = {section_file!r} (longest edge {size:.4g} m)")
        msg = (f"{what} breaks the element "
               f"size rule {size_rule_text(order)} for material {name!r}: "
               f"Cs = {cs:.1f} m/s, fmax = {fmax:g} Hz (mesh.fmax_hz), so allowed "
               f"(0, {limit:.4g}) m")
        if name == rule_material:
            raise ConfigError(msg)
        warnings.warn(msg + " (warning only: not the governing layer)", stacklevel=2)

    mesh_out = dict(element_size=h, fmax_hz=fmax, lining_elements=n_lining, order=order,
                    section_file=section.path if section is not None else "",
                    section_material_data=cell_data,
                    section_materials=dict(section.id_to_name) if section is not None else {},
                    rule_material=rule_material)
    lining_name = _require_str("tunnel.lining_material", tunnel["lining_material"])
    base_name = _require_str("tunnel.base_material", tunnel["base_material"])
    return GeometrySpec(domain=domain, mesh=mesh_out, tunnel=tunnel_out, layers=layers,
                        materials=used, absorbing_thickness=t_abs, rule_material=rule_material,
                        lining_material=lining_name, base_material=base_name,
                        section=section, notes=tuple(notes))


def _parse_tunnel(t: dict[str, Any], domain: dict[str, Any], t_abs: float, h: float) -> dict:
    depth, width = domain["depth"], domain["width_y"]
    ro = require_range("tunnel.outer_radius", t["outer_radius"], 0.0, None, lo_open=True)
    ri = require_range("tunnel.inner_radius", t["inner_radius"], 0.0, ro,
                       lo_open=True, hi_open=True)
    # the tunnel lies below the surface and above the absorbing layer at the bottom
    lo, hi = ro, depth - t_abs - ro
    if hi <= lo:
        raise ConfigError(
            f"config key 'tunnel.outer_radius' = {t['outer_radius']!r}: the tunnel does not fit "
            f"between the surface and the absorbing layer (domain.depth = {depth:g} m, "
            f"absorbing.thickness = {t_abs:g} m); allowed outer_radius < {(depth - t_abs) / 2:g}"
        )
    hd = require_range("tunnel.centre_depth", t["centre_depth"], lo, hi, lo_open=True,
                       hi_open=True)
    lim = width / 2.0 - t_abs - ro
    if lim <= 0:
        raise ConfigError(
            f"config key 'tunnel.outer_radius' = {t['outer_radius']!r}: the tunnel does not "
            f"fit across the box inside the absorbing layer (domain.width_y = {width:g} m, "
            f"absorbing.thickness = {t_abs:g} m)"
        )
    raw_y = t["centre_y"]
    if isinstance(raw_y, list):
        # several tunnels of the same section at the same depth (e.g. twin single-track tubes)
        if not 1 <= len(raw_y) <= 8:
            raise ConfigError(f"config key 'tunnel.centre_y' = {raw_y!r}: give a number or a "
                              "list of 1 to 8 numbers (the y of each tunnel centre, m)")
        yc: float | list[float] = [
            require_range(f"tunnel.centre_y[{i}]", v, -lim, lim, lo_open=True, hi_open=True)
            for i, v in enumerate(raw_y)
        ]
        ys = sorted(yc)
        gap = 2.5 * ro + 2.0 * h
        for a, b in zip(ys[:-1], ys[1:], strict=True):
            if b - a < gap:
                raise ConfigError(
                    f"config key 'tunnel.centre_y' = {raw_y!r}: tunnels at {a:g} and {b:g} m "
                    f"are closer than {gap:g} m (2.5 outer radii + 2 elements), so their O-grid "
                    "blocks would overlap"
                )
        if domain["half_model"] and not np.allclose(ys, sorted(-v for v in ys), atol=1e-9):
            raise ConfigError(
                f"config key 'tunnel.centre_y' = {raw_y!r}: a half model needs the tunnels "
                "symmetric about y = 0 (one at 0 and/or mirror pairs)"
            )
    elif domain["half_model"]:
        yc = require_range("tunnel.centre_y", raw_y, 0.0, 0.0)
    else:
        yc = require_range("tunnel.centre_y", raw_y, -lim, lim, lo_open=True, hi_open=True)
    d = require_range("tunnel.base_top_below_centre", t["base_top_below_centre"], 0.0, ri,
                      hi_open=True)
    if h > ro:
        raise ConfigError(
            f"config key 'mesh.element_size' = {h!r} is too coarse for the tunnel: allowed "
            f"(0, {ro:g}] m (tunnel.outer_radius), the O-grid needs several elements around it"
        )
    return dict(centre_depth=hd, centre_y=yc, inner_radius=ri, outer_radius=ro,
                base_top_below_centre=d,
                lining_material=_require_str("tunnel.lining_material", t["lining_material"]),
                base_material=_require_str("tunnel.base_material", t["base_material"]))


def resolved_geometry(spec: GeometrySpec) -> dict[str, Any]:
    """The geometry as config tables with every default filled (for config.resolved.json).

    Feeding the result back to :func:`parse_geometry` gives the same spec. Each material is
    written with its four SI properties only.
    """
    out: dict[str, Any] = {
        "domain": copy.deepcopy(spec.domain),
        "mesh": {k: copy.deepcopy(spec.mesh[k]) for k in MeshTable.defaults()},
    }
    if spec.tunnel is not None:
        out["tunnel"] = copy.deepcopy(spec.tunnel)
    elif spec.section is not None:
        # only the names matter for a section file (node sets "track" and "lining_inner")
        out["tunnel"] = dict(lining_material=spec.lining_material,
                             base_material=spec.base_material)
    if spec.layers:
        out["layers"] = [dict(top=t, bottom=b, material=m) for t, b, m in spec.layers]
    out["materials"] = copy.deepcopy(spec.materials)
    return out
