"""Vehicle-track coupled model (Zhai method): wheel-rail and fastener forces of a metro train
under AAR track irregularity. See docs/track.md.

The names below are imported from their modules on first use, so that the config parser
(``vtts_jax.track.config.resolve``) runs without importing JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> module
_EXPORTS = {
    "build_model": "config",
    "load": "config",
    "resolve": "config",
    "scenario": "config",
    "hertz_coefficient": "contact",
    "hertz_force": "contact",
    "linear_stiffness": "contact",
    "Settings": "params",
    "TrackModel": "params",
    "TrackParams": "params",
    "VehicleParams": "params",
    "check_arguments": "simulate",
    "check_result": "simulate",
    "explicit_dt_limit": "simulate",
    "geometry": "simulate",
    "simulate_batch": "simulate",
    "simulate_chunked": "simulate",
    "simulate_jit": "simulate",
    "static_wheel_load": "vehicle",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
