"""Time stepping of the soil model.

* :mod:`~vtts_jax.soil.solver.model_setup`: ``setup(mesh, materials, solver, time, absorbing)
  -> (Problem, SetupInfo)``, the set-up every path runs;
* :mod:`~vtts_jax.soil.solver.solve`: the core: :class:`Problem` (hashed by value), the one
  chunk of steps every run compiles, the differentiable ``solve(problem, system, forcing,
  saveat, n_steps)``; :mod:`~vtts_jax.soil.solver.saveat`: what a run records;
  :mod:`~vtts_jax.soil.solver.result`: the one result type (receivers first) and its files;
* :mod:`~vtts_jax.soil.solver.stream`: the streaming, checked, interruptible run of that chunk;
* :mod:`~vtts_jax.soil.solver.explicit`: the central-difference step (damping, boundary,
  constraints), the chunk's record layouts, energy, stable step;
* :mod:`~vtts_jax.soil.solver.lts`: local time stepping (levels, the substep filter);
* :mod:`~vtts_jax.soil.solver.assemble`, :mod:`~vtts_jax.soil.solver.setup`,
  :mod:`~vtts_jax.soil.solver.scheme`, :mod:`~vtts_jax.soil.solver.stability`: the set-up (the
  material arrays, its choices, its two passes, the stability check);
* :mod:`~vtts_jax.soil.solver.simulate`: :class:`SoilSolver`, the facade of ``setup`` with
  loads and receivers, ``run`` (= ``stream``) and ``records`` (= ``solve``);
  :mod:`~vtts_jax.soil.solver.growth`: the run checks.
"""
