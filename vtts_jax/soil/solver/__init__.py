"""Time stepping of the soil model.

* :mod:`~vtts_jax.soil.solver.solve`: the differentiable entry point ``solve(problem, system,
  forcing, saveat, n_steps)`` and its :class:`Problem` / :class:`Solution`;
* :mod:`~vtts_jax.soil.solver.explicit`: the central-difference step (damping, boundary,
  constraints), chunks, energy, stable step;
* :mod:`~vtts_jax.soil.solver.lts`: local time stepping (levels, the substep filter);
* :mod:`~vtts_jax.soil.solver.simulate`: :class:`SoilSolver`, the numpy setup of a model and
  the chunked, streaming, interruptible driver on top of ``solve``.
"""
