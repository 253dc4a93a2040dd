"""vtts-jax: a differentiable JAX simulator of ground vibration from metro trains in tunnels.

The chain is vehicle -> track (``vtts_jax.track``) -> tunnel and layered soil (``vtts_jax.soil``).
Everything inside is SI (N, m, s, kg, Pa); axes are x along the track, y across, z up with the
ground surface at z = 0.
"""

from vtts_jax.config import ConfigError

__all__ = ["ConfigError"]
__version__ = "0.1.0"
