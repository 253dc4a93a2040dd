"""Closed-form references the models are verified against: Lamb's problem (Pekeris' surface
response of a half-space to a buried or surface point load, :mod:`~vtts_jax.verification.lamb`).
Not imported by the models."""
