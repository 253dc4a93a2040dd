"""Config snippets shared by test modules."""

#: A small half-space soil model (8 x 8 x 6 m, 1 m elements, a 2 m absorbing layer) with its
#: [time] table open for a ``[time] duration``: ``HALFSPACE_SOIL.format(duration=0.03)``.
HALFSPACE_SOIL = """
[domain]
kind = "halfspace"
length_x = 8.0
width_y = 8.0
depth = 6.0
[mesh]
element_size = 1.0
fmax_hz = 10.0
[[layers]]
top = 0.0
bottom = 6.0
material = "soil"
[materials.soil]
density = 1900.0
youngs_modulus = 3.0e8
poisson_ratio = 0.25
damping_ratio = 0.02
[absorbing]
thickness = 2.0
[time]
duration = {duration}
chunk_steps = 25
"""
