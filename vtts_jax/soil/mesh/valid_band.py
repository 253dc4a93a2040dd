"""The valid band of a meshed model: up to which frequency its surface response can be trusted.

The band is the highest frequency at which the softest material the receivers see still has
``G_N`` grid points per shear wavelength (N GLL intervals per element, hex8 one),

    f_valid = N Cs / (G_N h)            [Hz]

with ``h`` the element size [m] in that material (the longest edge of a user section's cells of
it) and ``G_N`` :data:`VALID_BAND_POINTS_PER_WAVELENGTH`: the points per S wavelength at which
the 1/3-octave band levels of the Section 3 benchmark's surface FRFs stayed within 1 dB of a
converged reference at every point to 30 m (``benchmarks/valid_band_rule.py`` on
``benchmarks/results/sem_frf_convergence.json``; docs/response.md, "The valid band"). Band
levels are what ``spectra.csv`` and the broadband metrics are made of; the measurement includes
what a plane-wave rule leaves out (surface waves, the tunnel, the absorbing layer, the leapfrog
at the default step).

"The materials the receivers see" are the layers from the surface down to the deepest of the
receivers and the tunnel's bottom (the waves from the tunnel to the receivers cross them); a
model without layers (a user section) counts every material but the lining and the base.

``[mesh] fmax_hz`` is what the mesher's size rule is checked at (docs/soil_mesh.md); it is not
the valid band: hex8 at the paper's Cs / (6 fmax) is off by several dB well below fmax.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from vtts_jax.soil.fem.materials import wave_speeds_from_dict

#: Points per shear wavelength for 1/3-octave band levels within 1 dB to 30 m, by element order
#: (benchmarks/results/valid_band_rule.json, rounded up). Order 1 (hex8): the 0.5 m mesh to
#: 35.5 Hz (14.09; the 1 m mesh is 1.7 dB off in the 5 Hz band at 30 m already, an error that
#: no points-per-wavelength rule describes, and 1.1-1.3 dB at 12.5-16 Hz). Order 2: 2 m to
#: 28.2 Hz (8.87). Order 3: 3 m to 56.2 Hz (4.45). Orders 4 and 5 passed every band to the
#: study's 80 Hz, so their values are bounds: order 4 at 3 m (4.17), order 5 at 3 m (5.21).
#: Order 6 was the reference and takes order 5's.
VALID_BAND_POINTS_PER_WAVELENGTH = {1: 14.1, 2: 8.9, 3: 4.5, 4: 4.2, 5: 5.3, 6: 5.3}


@dataclass(frozen=True)
class ValidBand:
    """The valid band and what set it (SI)."""

    fmax_hz: float  # [Hz]
    material: str  # the governing material
    cs_m_s: float  # its shear-wave speed [m/s]
    element_size_m: float  # its element size [m]
    order: int
    points_per_wavelength: float

    def text(self) -> str:
        """What set the band, in words (the report's line)."""
        return (f"{self.points_per_wavelength:g} points per shear wavelength at order "
                f"{self.order} in '{self.material}' (Cs {self.cs_m_s:.0f} m/s, "
                f"{self.element_size_m:g} m elements), the rule measured for 1/3-octave levels "
                "within 1 dB to 30 m, docs/response.md")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def valid_band(spec, depth_seen: float) -> ValidBand:
    """The :class:`ValidBand` of a geometry spec whose receivers and sources reach down to
    ``depth_seen`` [m below the surface]."""
    order = int(spec.mesh.get("order", 1))
    g = VALID_BAND_POINTS_PER_WAVELENGTH[order]
    h = float(spec.mesh["element_size"])
    names = list(spec.materials)
    if spec.layers:
        seen = [name for top, _, name in spec.layers if top < depth_seen - 1e-9] or [
            spec.layers[0][2]]
    else:
        seen = [n for n in names if n not in (spec.lining_material, spec.base_material)] or names
    from vtts_jax.soil.mesh.config import longest_edges_by_material

    edges = (longest_edges_by_material(spec.section, len(names)) if spec.section is not None
             else [0.0] * len(names))
    best = None
    for name in dict.fromkeys(seen):
        size = max(h, edges[names.index(name)])
        cs = float(wave_speeds_from_dict(spec.materials[name])[1])
        f = order * cs / (g * size)
        if best is None or f < best.fmax_hz:
            best = ValidBand(f, name, cs, size, order, g)
    return best
