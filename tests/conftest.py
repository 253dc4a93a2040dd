"""Shared fixtures of the test suite: models that several tests (and files) use are built once
per session.

``reduced_tunnel(length_x, absorbing)``: the reduced paper tunnel (half model, H = 13 m, the
paper's four layers, 1 m elements, one lining element) of the local-time-stepping and PML
tests, as ``(mesh, material table)``; cached per argument pair.

Compiled programs are shared too: the session runs with JAX's persistent compilation cache in a
fresh temporary directory (removed at the end), and the CLI tests' subprocesses inherit it
through ``JAX_COMPILATION_CACHE_DIR``, so a program that one test (or process) compiled is read
back, not compiled again, by the next. Set ``JAX_COMPILATION_CACHE_DIR`` yourself to keep a
cache across runs (the timings in ``benchmarks/results/test_suite.json`` are fresh ones).
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
import warnings

import pytest

_OWN_CACHE: str | None = None


def pytest_configure(config):
    """Switch on the session's compilation cache before any test imports JAX."""
    global _OWN_CACHE
    if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        _OWN_CACHE = tempfile.mkdtemp(prefix="vtts-jax-cache-")
        os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWN_CACHE
    # most of the suite's programs compile in 0.1-1 s, under JAX's default 1 s threshold
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")
    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs",
                      float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def pytest_unconfigure(config):
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)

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
