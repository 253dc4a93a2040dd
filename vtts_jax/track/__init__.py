"""Vehicle-track coupled model (Zhai method): wheel-rail and fastener forces of a metro train
under AAR track irregularity. See docs/track.md.

The names below are imported from their modules on first use, so that the config parser
(``vtts_jax.track.config.resolve``) runs without importing JAX.
"""

from __future__ import annotations

from vtts_jax.lazy import lazy_exports

#: public name -> the submodule that defines it
_EXPORTS = {
    "build_model": "factory",
    "load": "factory",
    "resolve": "config",
    "scenario": "config",
    "hertz_coefficient": "contact",
    "hertz_force": "contact",
    "linear_stiffness": "contact",
    "Settings": "params",
    "TrackModel": "params",
    "TrackParams": "params",
    "VehicleParams": "params",
    "check_arguments": "checks",
    "check_result": "checks",
    "explicit_dt_limit": "checks",
    "geometry": "simulate",
    "simulate_batch": "runners",
    "simulate_chunked": "runners",
    "simulate_jit": "runners",
    "static_wheel_load": "vehicle",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, globals(), {k: (m, k) for k, m in _EXPORTS.items()})
