"""Loads on the soil model: point and moving loads, nodal series and their time functions
(:mod:`~vtts_jax.soil.sources.loads`), a train's fastener forces as loads on the track
(:mod:`~vtts_jax.soil.sources.train_loads`).

This package's namespace stays JAX-free (the config checks import it before JAX).
"""

#: Half of the 1435 mm standard gauge [m] (rail centre line to track centre line).
STANDARD_HALF_GAUGE = 0.7175
