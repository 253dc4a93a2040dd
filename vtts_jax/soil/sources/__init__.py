"""Loads on the soil model: point and moving loads, nodal series and their time functions
(:mod:`~vtts_jax.soil.sources.loads`), a train's fastener forces as loads on the track
(:mod:`~vtts_jax.soil.sources.train_loads`)."""
