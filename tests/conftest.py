"""Shared fixtures of the test suite: models that several tests (and files) use are built once
per session.

``reduced_tunnel(length_x, absorbing)``: the reduced paper tunnel (half model, H = 13 m, the
paper's four layers, 1 m elements, one lining element) of the local-time-stepping and PML
tests, as ``(mesh, material table)``; cached per argument pair.
"""

from __future__ import annotations

import functools
import warnings

import pytest

#: the paper's layers to 26 m (Table 3), top and bottom [m], material
PAPER_LAYERS = [(0.0, 8.0, "soil_0_8m"), (8.0, 12.0, "soil_8_12m"), (12.0, 16.0, "soil_12_16m"),
                (16.0, 26.0, "soil_16_36m")]


@functools.cache
def _reduced_tunnel(length_x: float, absorbing: float):
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry

    cfg = {"domain": {"kind": "tunnel", "length_x": length_x, "width_y": 28.0, "depth": 26.0,
                      "half_model": True},
           "mesh": {"element_size": 1.0, "fmax_hz": 25.0, "lining_elements": 1},
           "absorbing": {"thickness": absorbing},
           "tunnel": {"centre_depth": 13.0},
           "layers": [{"top": a, "bottom": b, "material": m} for a, b, m in PAPER_LAYERS]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reduced mesh breaks the 40 Hz size rule: warned
        return build_mesh(parse_geometry(cfg))[:2]


@pytest.fixture(scope="session")
def reduced_tunnel():
    """``reduced_tunnel(length_x [m], absorbing [m] = 5.0) -> (ExtrudedMesh, MaterialTable)``."""
    return lambda length_x, absorbing=5.0: _reduced_tunnel(float(length_x), float(absorbing))
