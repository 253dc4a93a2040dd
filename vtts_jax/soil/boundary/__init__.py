"""The soil model's outer boundary: the graded damping layer with Lysmer dashpots
(:mod:`~vtts_jax.soil.boundary.absorbing`) and the stabilised CFS PML
(:mod:`~vtts_jax.soil.boundary.pml`); their settings are
:class:`~vtts_jax.soil.boundary.spec.AbsorbingSpec` (the ``[absorbing]`` table)."""
