"""Time stepping of the soil model.

* :mod:`~vtts_jax.soil.solver.solve`: the core: :class:`Problem` (hashed by value),
  :class:`SaveAt`, the one chunk of steps every run compiles, the differentiable
  ``solve(problem, system, forcing, saveat, n_steps)`` and its :class:`Solution`;
* :mod:`~vtts_jax.soil.solver.stream`: the streaming, checked, interruptible run of that chunk;
* :mod:`~vtts_jax.soil.solver.explicit`: the central-difference step (damping, boundary,
  constraints), the chunk's record layouts, energy, stable step;
* :mod:`~vtts_jax.soil.solver.lts`: local time stepping (levels, the substep filter);
* :mod:`~vtts_jax.soil.solver.assemble`, :mod:`~vtts_jax.soil.solver.setup`,
  :mod:`~vtts_jax.soil.solver.scheme`, :mod:`~vtts_jax.soil.solver.stability`: the set-up (the
  material arrays, its choices, its two passes, the stability check);
* :mod:`~vtts_jax.soil.solver.simulate`: :class:`SoilSolver`, the set-up facade with ``run``
  (= ``stream``) and ``records`` (= ``solve``); :mod:`~vtts_jax.soil.solver.result` and
  :mod:`~vtts_jax.soil.solver.growth`: its result files and run checks.
"""
