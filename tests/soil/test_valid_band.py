"""The valid band (soil/mesh/valid_band.py): N Cs / (G_N h) for the softest material between the
surface and the deepest of the tunnel and the receivers, with the measured G_N."""

import copy
import tomllib
from pathlib import Path

import pytest

from vtts_jax.soil.mesh.config import parse_geometry
from vtts_jax.soil.mesh.valid_band import VALID_BAND_POINTS_PER_WAVELENGTH, valid_band

ROOT = Path(__file__).resolve().parents[2]
GEOMETRY = ("domain", "mesh", "tunnel", "layers", "materials", "absorbing")


def _spec(**mesh):
    cfg = tomllib.loads((ROOT / "configs/quickstart.toml").read_text())
    cfg = {k: copy.deepcopy(v) for k, v in cfg.items() if k in GEOMETRY}
    cfg["mesh"].update(mesh)
    return parse_geometry(cfg)


def test_hex8_quickstart_band_is_the_upper_layer_at_the_measured_rule():
    spec = _spec()
    vb = valid_band(spec, depth_seen=11.0)
    assert vb.material == "soil_0_8m" and vb.order == 1
    # Cs = 197.2 m/s, 1 m elements, 14.1 points per wavelength: 14.0 Hz, not fmax_hz = 30
    assert vb.fmax_hz == pytest.approx(vb.cs_m_s / (14.1 * 1.0))
    assert 13.5 < vb.fmax_hz < 14.5


def test_order_n_band_scales_with_the_order_and_the_element():
    spec = _spec(order=4, element_size=3.0, fmax_hz=20.0)
    vb = valid_band(spec, depth_seen=11.0)
    g = VALID_BAND_POINTS_PER_WAVELENGTH[4]
    assert vb.fmax_hz == pytest.approx(4 * vb.cs_m_s / (g * 3.0))
    assert vb.fmax_hz > 60.0


def test_a_softer_layer_below_what_the_receivers_see_does_not_govern():
    cfg = tomllib.loads((ROOT / "configs/quickstart.toml").read_text())
    cfg = {k: copy.deepcopy(v) for k, v in cfg.items() if k in GEOMETRY}
    cfg["materials"]["soil_8_12m"]["youngs_modulus"] = 60e6  # softer, 8-20 m deep
    cfg["mesh"]["rule_material"] = "soil_8_12m"
    cfg["mesh"]["fmax_hz"] = 10.0
    spec = parse_geometry(cfg)
    assert valid_band(spec, depth_seen=6.0).material == "soil_0_8m"
    assert valid_band(spec, depth_seen=11.0).material == "soil_8_12m"
