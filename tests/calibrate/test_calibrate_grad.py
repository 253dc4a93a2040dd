"""Gradient of the FRF misfit (through the bounded transform, the checkpointed scan and the
DFT) vs float64 central differences, reverse and forward mode, on a tiny model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.calibrate.fit import forward_mode
from vtts_jax.calibrate.misfit import Misfit
from vtts_jax.calibrate.model import FRFModel
from vtts_jax.calibrate.transforms import parse_parameters


def tiny_config(dtype="float64"):
    return {
        "domain": {"kind": "halfspace", "length_x": 4.0, "width_y": 8.0, "depth": 4.0,
                   "half_model": True},
        "mesh": {"element_size": 1.0, "fmax_hz": 40.0},
        "absorbing": {"thickness": 1.0, "kind": "damping"},
        "solver": {"symmetry_x0": True},
        "time": {"duration": 0.06, "dtype": dtype},
        "loads": {"point": [{"position": [0.0, 0.0, -2.0], "component": "z",
                             "time_function": "ricker", "amplitude": 0.25, "f0": 60.0}]},
        "receivers": [{"name": "A", "x": 0.0, "y": 0.0, "z": 0.0},
                      {"name": "B", "x": 0.0, "y": 2.0, "z": 0.0}],
        "layers": [{"top": 0.0, "bottom": 4.0, "material": "soil"}],
        "materials": {"soil": {"density": 1900.0, "shear_wave_speed": 250.0,
                               "p_wave_speed": 468.0, "damping_ratio": 0.04}},
    }


PARAMS = [dict(material="soil", name="cs", lower=150.0, upper=350.0, start=230.0),
          dict(material="soil", name="cp", lower=380.0, upper=700.0, start=500.0),
          dict(material="soil", name="xi", lower=0.005, upper=0.1, start=0.03)]


def _gradients(m: FRFModel, forward: bool, h: float = 1e-5):
    """(reverse-mode, forward-mode or None, central-difference) gradients of the log misfit at
    the start against data = the true model's FRF x (1 + 0.1 i)."""
    data = m.predict_complex(m.true_theta()) * (1.0 + 0.1j)
    mis = Misfit(data, np.ones(data.shape), "log", 1.0)

    def loss(z):
        re, im = m.predict(m.transform.to_physical(z))
        return mis.loss(re, im)

    z0 = jnp.asarray(m.transform.start())
    g_rev = np.asarray(jax.jit(jax.grad(loss))(z0))
    g_fwd = np.asarray(jax.jit(jax.grad(forward_mode(loss)))(z0)) if forward else None
    f = jax.jit(loss)
    fd = np.array([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)])
    return g_rev, g_fwd, fd


@pytest.mark.slow
def test_misfit_gradient_matches_float64_central_differences():
    with jax.enable_x64(True):
        cfg = tiny_config()
        params = parse_parameters(PARAMS, ["soil"])
        freqs = np.array([35.0, 40.0, 45.0])
        m = FRFModel(cfg, params, freqs)
        g_rev, g_fwd, fd = _gradients(m, forward=True)
        print("grad rev", g_rev, "fwd", g_fwd, "fd", fd)
        rel_rev = np.abs(g_rev - fd) / np.abs(fd)
        rel_fwd = np.abs(g_fwd - fd) / np.abs(fd)
        print("relative error reverse", rel_rev, "forward", rel_fwd)
        assert np.all(np.abs(fd) > 0)
        assert rel_rev.max() <= 1e-4 and rel_fwd.max() <= 1e-4


@pytest.mark.parametrize("order", [1, 2])
def test_constant_q_misfit_gradient_matches_central_differences(order):
    """The same with constant-Q damping on hex8 (order 1: the memory fields through the hex8
    operator's hand-written derivatives) and on order-2 spectral elements: the gradient
    reaches Cs, Cp and xi through the unrelaxed moduli and the fitted anelastic
    coefficients."""
    with jax.enable_x64(True):
        cfg = tiny_config()
        if order > 1:
            cfg["mesh"].update(order=order, fmax_hz=20.0)
        cfg["solver"].update(damping="constant_q", constant_q_reference_hz=30.0)
        cfg["time"]["duration"] = 0.04
        params = parse_parameters(PARAMS, ["soil"])
        freqs = np.array([35.0, 40.0, 45.0])
        m = FRFModel(cfg, params, freqs)
        assert getattr(m.mesh, "order", 1) == order and m.solver.arrays.attenuation is not None
        g_rev, _, fd = _gradients(m, forward=False)
    rel = np.abs(g_rev - fd) / np.abs(fd)
    print(f"order {order}, constant Q: grad", g_rev, "fd", fd, "relative error", rel)
    assert np.all(np.abs(fd) > 0)
    assert rel.max() <= 1e-4, (g_rev, fd, rel)
