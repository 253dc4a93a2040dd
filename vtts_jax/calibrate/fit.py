"""One function for a whole calibration: :func:`calibrate` (model, data, parameters, optimiser).

The loss in the optimiser's unbounded variables is ``z -> theta = transform(z) -> model FRF ->
misfit``. Its gradient (``gradient =``):

* ``"reverse"`` (default): ``jax.grad`` through the checkpointed scan of
  ``SoilSolver.records`` (memory: the states at the chunk boundaries plus one chunk,
  ~2 sqrt(n_steps) states, and the operator's inputs per step of the chunk being recomputed).
  The internal force carries its own transposes (``soil.operator``), so a gradient costs a
  few forward runs whatever the number of parameters (``benchmarks/bench_calibration.py``).
* ``"forward"``: forward mode, one tangent per parameter (``jax.jvp`` vmapped over the
  basis; primal once), wrapped as a ``jax.custom_vjp`` so that optax's line search, which
  asks for ``value_and_grad``, gets it too. Memory: (1 + n) states, nothing stored over time;
  its cost grows with the number of parameters (for 3 it measured slower than reverse mode).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.calibrate.config import CalibrationTable
from vtts_jax.calibrate.data import FRFData
from vtts_jax.calibrate.misfit import Misfit
from vtts_jax.calibrate.model import FRFModel
from vtts_jax.calibrate.optimise import Optimiser, minimise
from vtts_jax.calibrate.transforms import Parameter
from vtts_jax.calibrate.uncertainty import gauss_newton
from vtts_jax.config import ConfigError


@dataclass
class CalibrationResult:
    labels: list[str]
    theta0: np.ndarray
    theta: np.ndarray
    loss0: float
    loss: float
    h0: np.ndarray  # (P, n_f) model FRF at the start
    h: np.ndarray  # at the optimum
    history: list[dict[str, Any]]
    stop_reason: str
    uncertainty: dict[str, Any] | None = None
    info: dict[str, Any] = field(default_factory=dict)


def weights_for(data: FRFData, band: tuple[float, float],
                point_weights: dict[str, float] | None = None) -> np.ndarray:
    """(P, n_f) weights: point weight inside the band [f_lo, f_hi], zero outside."""
    inside = (data.freqs >= band[0] - 1e-9) & (data.freqs <= band[1] + 1e-9)
    pw = np.array([(point_weights or {}).get(n, 1.0) for n in data.points])
    return pw[:, None] * inside[None, :].astype(float)


GRADIENTS = ("forward", "reverse")


def forward_mode(f: Callable) -> Callable:
    """``f(z)`` (scalar) whose reverse-mode derivative is computed by forward mode."""
    def vg(z):
        basis = jnp.eye(z.shape[0], dtype=z.dtype)
        return jax.vmap(lambda v: jax.jvp(f, (z,), (v,)), out_axes=(None, 0))(basis)

    @jax.custom_vjp
    def g(z):
        return f(z)

    def fwd(z):
        return vg(z)

    def bwd(tangents, ct):
        return (ct * tangents,)

    g.defvjp(fwd, bwd)
    return g


_CAL = CalibrationTable()  # the keyword defaults: one place, the [calibration] table


def calibrate(
    model: FRFModel,
    data: FRFData,
    parameters: Sequence[Parameter] | None,
    optimiser: Optimiser,
    *,
    band: tuple[float, float] = _CAL.band,
    point_weights: dict[str, float] | None = None,
    misfit_kind: str = _CAL.misfit,
    phase_weight: float = _CAL.phase_weight,
    state_path: str | Path | None = None,
    resume: bool = False,
    callback: Callable[[dict[str, Any]], None] | None = None,
    uncertainty: bool = _CAL.uncertainty,
    gradient: str = _CAL.gradient,
) -> CalibrationResult:
    """Fit ``parameters`` (default: the model's) of ``model`` to ``data``; see the module doc.

    ``data`` must hold the model's receivers by name (others are ignored) on the model's
    frequencies.
    """
    if parameters is not None:
        want = [p.label for p in parameters]
        have = [p.label for p in model.params]
        for i, lab in enumerate(want):
            if lab not in have:
                raise ConfigError(f"parameter {i} {lab!r} is not a parameter of the model; the "
                                  f"model was built for: {', '.join(have)}")
        if want != have or [p for p in parameters] != model.params:
            raise ConfigError(f"parameters {want} must equal the model's parameters {have} "
                              "(bounds included: they fix its time step)")
    missing = [n for n in data.points if n not in model.receiver_names]
    if missing:
        raise ConfigError(f"data column 'point' = {missing[0]!r} is not a receiver of the "
                          f"model; its receivers are: {', '.join(model.receiver_names)}")
    if data.freqs.shape != model.freqs.shape or not np.allclose(data.freqs, model.freqs):
        raise ConfigError("data column 'f_Hz' differs from the model's frequencies")
    idx = [model.receiver_names.index(n) for n in data.points]
    w = weights_for(data, band, point_weights)
    mis = Misfit(data.h, w, misfit_kind, phase_weight)
    if gradient not in GRADIENTS:
        raise ConfigError(f"config key 'calibration.gradient' = {gradient!r} is not allowed; "
                          f"choose one of: {', '.join(GRADIENTS)}")

    def pick(re_im):
        return tuple(x[jnp.asarray(idx)] for x in re_im)

    def loss_plain(z):
        re, im = pick(model.predict(model.transform.to_physical(z)))
        return mis.loss(re, im)

    loss = forward_mode(loss_plain) if gradient == "forward" else loss_plain

    def residuals(theta):
        re, im = pick(model.predict(theta))
        return mis.residuals(re, im)

    eval_fn = jax.jit(lambda th: pick(model.predict(th)))

    def at(theta):
        with jax.enable_x64(model.float64):
            re, im = eval_fn(jnp.asarray(theta, model.dtype))
            lo = float(mis.loss(re, im))
        return np.asarray(re, float) + 1j * np.asarray(im, float), lo

    theta0 = model.start_theta()
    h0, loss0 = at(theta0)
    with jax.enable_x64(model.float64):
        res = minimise(loss, model.transform.start(), optimiser, state_path=state_path,
                       resume=resume, callback=callback, dtype=model.dtype)
        theta = np.asarray(model.transform.to_physical(jnp.asarray(res.z)), float)
    h, loss_final = at(theta)
    unc = None
    if uncertainty:
        with jax.enable_x64(model.float64):
            unc = gauss_newton(residuals, theta, model.dtype)
    return CalibrationResult(
        [p.label for p in model.params], theta0, theta, loss0, loss_final, h0, h, res.history,
        res.stop_reason, unc, info=dict(weights=w, misfit=mis),
    )
