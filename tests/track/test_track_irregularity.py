"""AAR track irregularity: spectrum, band variance, profiles, interpolation, validation."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from vtts_jax.config import ConfigError
from vtts_jax.track.irregularity import (
    AAR_AV_CM2_RAD_PER_M,
    AAR_OMEGA_C_RAD_PER_M,
    IrregularityParams,
    aar_psd,
    band_rms,
    band_variance,
    from_config,
    generate_profile,
    make_grid,
    profile_at,
    validate,
)

CLASSES = [1, 2, 3, 4, 5, 6]

# jitted once for the whole file: eager op-by-op dispatch would dominate the test time
gen = jax.jit(generate_profile)
interp = jax.jit(profile_at, static_argnames="method")


def test_table1_constants():
    np.testing.assert_array_equal(
        AAR_AV_CM2_RAD_PER_M, [1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339]
    )
    np.testing.assert_array_equal(AAR_OMEGA_C_RAD_PER_M, [0.8245] * 6)


def test_psd_formula_and_units():
    # Hand evaluation of k Av Wc^2 / (W^2 (W^2 + Wc^2)) [cm^2/(rad/m)] times 1e-4 -> m^2/(rad/m).
    with jax.enable_x64(True):
        om = np.array([0.1, 0.8245, 1.0, 5.0, 12.0])
        for c in CLASSES:
            av, wc = AAR_AV_CM2_RAD_PER_M[c - 1], AAR_OMEGA_C_RAD_PER_M[c - 1]
            ref = 1e-4 * 0.25 * av * wc**2 / (om**2 * (om**2 + wc**2))
            np.testing.assert_allclose(np.asarray(aar_psd(om, c)), ref, rtol=1e-13)
            np.testing.assert_allclose(np.asarray(aar_psd(om, c, k=1.0)), 4 * ref, rtol=1e-13)
        # traced class index, broadcast against omega
        got = jax.jit(lambda c: aar_psd(om[:, None], c))(jnp.arange(1, 7))
        assert got.shape == (5, 6)
        np.testing.assert_allclose(np.asarray(got[:, 5]), np.asarray(aar_psd(om, 6)), rtol=1e-13)
    # a traced class outside 1..6 cannot raise: it gives NaN rather than wrapping to class 6
    bad = jax.jit(lambda c: aar_psd(1.0, c))(jnp.array([0, 7, -1]))
    assert bool(jnp.all(jnp.isnan(bad)))
    zbad = gen(jax.random.PRNGKey(0), 0.1 * np.arange(1000), 0)
    assert bool(jnp.all(jnp.isnan(zbad)))


@pytest.mark.parametrize("band", [(0.5, 50.0), (1.0, 50.0), (0.3, 300.0), (2.0, 2.5)])
def test_band_variance_equals_integral_of_psd(band):
    wmin, wmax = band
    for c in CLASSES:
        av, wc = 1e-4 * AAR_AV_CM2_RAD_PER_M[c - 1], AAR_OMEGA_C_RAD_PER_M[c - 1]
        ref = quad(
            lambda w, av=av, wc=wc: 0.25 * av * wc**2 / (w**2 * (w**2 + wc**2)),
            2 * np.pi / wmax,
            2 * np.pi / wmin,
            limit=200,
            epsabs=0.0,
            epsrel=1e-13,
        )[0]
        with jax.enable_x64(True):
            np.testing.assert_allclose(float(band_variance(c, wmin, wmax)), ref, rtol=1e-9)
        # float32: the cancellation-free bin integral keeps full single precision
        np.testing.assert_allclose(float(band_variance(c, wmin, wmax)), ref, rtol=2e-6)


@pytest.mark.parametrize("m", [4000, 4001])
def test_profile_zero_mean_and_exact_variance(m):
    x = 0.05 * np.arange(m)
    for c in (1, 6):
        z = gen(jax.random.PRNGKey(c), x, c)
        assert z.dtype == jnp.float32 and z.shape == (m,)
        var = float(band_variance(c))
        assert abs(float(np.mean(np.asarray(z)))) < 1e-6 * np.sqrt(var)
        np.testing.assert_allclose(np.mean(np.asarray(z, np.float64) ** 2), var, rtol=1e-5)
        with jax.enable_x64(True):
            z64 = gen(jax.random.PRNGKey(c), jnp.asarray(x, jnp.float64), c)
            assert z64.dtype == jnp.float64
            msq = float(np.mean(np.asarray(z64) ** 2))
            np.testing.assert_allclose(msq, float(band_variance(c)), rtol=1e-11)
            assert abs(float(np.mean(np.asarray(z64)))) < 1e-12 * np.sqrt(var)


def test_profile_at_nyquist_band_edge_keeps_variance():
    # wavelength_min = 2 dx puts the band edge at the Nyquist bin (even M).
    x = 0.1 * np.arange(2048)
    z = gen(jax.random.PRNGKey(3), x, 4, wavelength_min=0.2, wavelength_max=100.0)
    msq = float(np.mean(np.asarray(z, np.float64) ** 2))
    np.testing.assert_allclose(msq, float(band_variance(4, 0.2, 100.0)), rtol=1e-5)


def _welch_ratio(z, dx, track_class, nperseg):
    """Ensemble-mean Welch PSD in m^2/(rad/m) over the target, and the Welch angular bins."""
    f, p = welch(np.asarray(z, np.float64), fs=1.0 / dx, nperseg=nperseg, axis=-1)
    # one-sided per (1/m) -> one-sided per (rad/m): S_Omega = S_f / (2 pi)
    p = p.reshape(-1, p.shape[-1]).mean(axis=0) / (2 * np.pi)
    om = 2 * np.pi * f
    with jax.enable_x64(True):
        target = np.asarray(aar_psd(om[1:], track_class))
    return om[1:], p[1:] / target


@partial(jax.jit, static_argnums=2)
def _ensemble(key, x, n_real, wmin, wmax):
    """(6, n_real, len(x)) profiles, classes 1..6, independent keys for every class."""
    keys = jax.random.split(key, (6, n_real))
    per_class = jax.vmap(generate_profile, in_axes=(0, None, None, None, None))
    return jax.vmap(per_class, in_axes=(0, None, 0, None, None))(
        keys, x, jnp.arange(1, 7), wmin, wmax
    )


def welch_errors(band, n_real, nperseg=4096, m=2**14, dx=0.1, n_batch=64, seed=2024):
    """Per class: max |Welch / target - 1| over the band less one Welch bin at each edge, the
    number of bins compared, the worst edge-bin error, and the largest out-of-band ratio."""
    wmin, wmax = band
    x = dx * np.arange(m)
    w1, w2 = 2 * np.pi / wmax, 2 * np.pi / wmin
    sums = None
    for b in range(n_real // n_batch):
        z = _ensemble(jax.random.fold_in(jax.random.PRNGKey(seed), b), x, n_batch, wmin, wmax)
        ratios = [_welch_ratio(z[ci], dx, c, nperseg) for ci, c in enumerate(CLASSES)]
        r = np.stack([q[1] for q in ratios])
        sums = r if sums is None else sums + r
        om = ratios[0][0]
    ratio = sums / (n_real // n_batch)
    d_om = om[0]
    band_mask = (om >= w1) & (om <= w2)
    inner = (om >= w1 + d_om) & (om <= w2 - d_om)
    far_above = om > w2 + 10 * d_om
    out = []
    for ci in range(6):
        err = np.abs(ratio[ci] - 1.0)
        out.append(
            dict(
                max_err=float(err[inner].max()),
                n_bins=int(inner.sum()),
                edge_err=float(err[band_mask & ~inner].max()),
                out_of_band=float(ratio[ci][far_above].max()),
            )
        )
    return out


@pytest.mark.parametrize("band", [(0.5, 50.0), (1.0, 25.0)])
def test_welch_psd_matches_target_all_classes(band):
    """128 realisations per class (independent keys) of 16384 points at dx = 0.1 m (1638 m);
    Welch with Hann segments of 4096 points (409.6 m, bin 0.0153 rad/m, 50 % overlap, 7 per
    realisation: 896 segments per class). The Welch bin at each band edge, whose main lobe
    straddles the cut-off, is left out (it reads ~10-40 % low: leakage, not a generator error)."""
    for c, e in zip(CLASSES, welch_errors(band, n_real=128), strict=True):
        assert e["n_bins"] > 100
        assert e["max_err"] < 0.10, (c, e)
        # outside the band only leakage remains
        assert e["out_of_band"] < 1e-3, (c, e)


@pytest.mark.slow
def test_welch_psd_matches_target_many_realisations():
    """1024 realisations per class: the statistical scatter shrinks ~ 1/sqrt(N), so the match
    tightens to 3 %; what remains is estimator bias (window smoothing of a steep spectrum)."""
    for band in [(0.5, 50.0), (1.0, 25.0)]:
        errs = welch_errors(band, n_real=1024)
        for c, e in zip(CLASSES, errs, strict=True):
            print(f"band {band} class {c}: {e}")
            assert e["max_err"] < 0.03, (c, e)


def test_keys_and_determinism():
    x = 0.1 * np.arange(1000)
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    z1 = gen(k1, x, 3)
    np.testing.assert_array_equal(np.asarray(z1), np.asarray(gen(k1, x, 3)))
    z2 = gen(k2, x, 3)
    # independent realisations: low correlation, not just a different bit
    rho = float(np.corrcoef(z1, z2)[0, 1])
    assert abs(rho) < 0.5
    assert np.max(np.abs(np.asarray(z1) - np.asarray(z2))) > 0.1 * np.std(z1)


def test_vmap_over_class_key_and_grid_equals_loop():
    x = 0.1 * np.arange(1000)
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    classes = jnp.arange(1, 7)
    batched = jax.jit(
        jax.vmap(jax.vmap(lambda kk, c: generate_profile(kk, x, c), (None, 0)), (0, None))
    )(keys, classes)
    for i in range(2):
        for j, c in enumerate(CLASSES):
            ref = gen(keys[i], x, c)
            np.testing.assert_allclose(np.asarray(batched[i, j]), np.asarray(ref), rtol=1e-5,
                                       atol=1e-6 * float(np.std(ref)))
    # grids of one shape but different spacing/origin: vmap over x as well
    xs = jnp.stack([x, 0.05 * np.arange(1000) - 3.0])
    zb = jax.jit(jax.vmap(generate_profile, (None, 0, None, None, None)))(
        keys[0], xs, 2, 0.5, 40.0
    )
    for i in range(2):
        ref = gen(keys[0], xs[i], 2, 0.5, 40.0)
        np.testing.assert_allclose(np.asarray(zb[i]), np.asarray(ref), rtol=1e-5, atol=1e-8)


def test_class_ordering():
    rms = [float(band_rms(c)) for c in CLASSES]
    assert all(a > b for a, b in zip(rms, rms[1:], strict=False))
    x = 0.1 * np.arange(4000)
    key = jax.random.PRNGKey(11)
    zs = [gen(key, x, c) for c in CLASSES]
    sample_rms = [float(np.sqrt(np.mean(np.asarray(z, np.float64) ** 2))) for z in zs]
    assert all(a > b for a, b in zip(sample_rms, sample_rms[1:], strict=False))
    # all classes share Omega_c, so one key gives the same shape scaled by sqrt(Av)
    scale = np.sqrt(AAR_AV_CM2_RAD_PER_M[0] / AAR_AV_CM2_RAD_PER_M[5])
    np.testing.assert_allclose(np.asarray(zs[0]), scale * np.asarray(zs[5]), rtol=1e-4,
                               atol=1e-6 * sample_rms[0])


def test_gradients_wrt_band_and_k():
    with jax.enable_x64(True):
        x = jnp.asarray(0.05 * np.arange(3000), jnp.float64)
        key = jax.random.PRNGKey(5)

        def scalars(p):
            z = generate_profile(key, x, 2, p[0], p[1], p[2])
            return jnp.stack([jnp.mean(z**2), jnp.max(jnp.abs(z))])

        p0 = jnp.array([0.5, 40.0, 0.25])
        jac = jax.jit(jax.jacrev(scalars))(p0)  # rows: mean z^2, max |z|
        assert bool(jnp.all(jnp.isfinite(jac)))
        g = jac[0]
        # closed form: d/dk var = var / k; d var / d wl_max = S(W1) * 2 pi / wl_max^2;
        # d var / d wl_min = -S(W2) * 2 pi / wl_min^2
        var = float(band_variance(2, 0.5, 40.0))
        w1, w2 = 2 * np.pi / 40.0, 2 * np.pi / 0.5
        np.testing.assert_allclose(float(g[2]), var / 0.25, rtol=1e-9)
        np.testing.assert_allclose(float(g[1]), float(aar_psd(w1, 2)) * 2 * np.pi / 40.0**2,
                                   rtol=1e-9)
        np.testing.assert_allclose(float(g[0]), -float(aar_psd(w2, 2)) * 2 * np.pi / 0.5**2,
                                   rtol=1e-9)
        # central differences of the non-quadratic max |z|, all three at once (small steps:
        # the band edge must not cross a Fourier bin edge, where z has a kink)
        steps = jnp.diag(jnp.array([1e-7, 1e-5, 1e-6]))
        f = jax.jit(jax.vmap(lambda p: scalars(p)[1]))
        fd = (f(p0 + steps) - f(p0 - steps)) / (2 * jnp.diag(steps))
        np.testing.assert_allclose(np.asarray(jac[1]), np.asarray(fd), rtol=1e-5, atol=1e-12)


def test_profile_at_interpolates_and_differentiates():
    x = 0.1 * np.arange(500) - 10.0
    z = gen(jax.random.PRNGKey(1), x, 5)
    # at the nodes, up to float32 rounding of the position (x ~ 40 m: ~4e-6 m)
    np.testing.assert_allclose(np.asarray(interp(jnp.asarray(x[:50]), x, z)),
                               np.asarray(z[:50]), rtol=0, atol=1e-4 * float(np.std(z)))
    with jax.enable_x64(True):
        x64, z64 = jnp.asarray(x), jnp.asarray(z, jnp.float64)
        np.testing.assert_allclose(np.asarray(interp(x64, x64, z64)), np.asarray(z64),
                                   rtol=1e-12, atol=1e-15)
    xq = np.random.default_rng(0).uniform(x[0], x[-1], 200)
    np.testing.assert_allclose(np.asarray(interp(xq, x, z)), np.interp(xq, x, np.asarray(z)),
                               rtol=1e-4, atol=1e-5 * float(np.std(z)))
    # slope between nodes 10 and 11
    slope = jax.grad(lambda q: interp(q, x, z))(jnp.float32(x[10] + 0.03))
    np.testing.assert_allclose(float(slope), float((z[11] - z[10]) / 0.1), rtol=1e-3)
    # each wheel at its own position, vmapped over time steps
    wheels = jnp.array([0.0, 2.2, 12.6, 14.8])
    t = jnp.linspace(0.0, 1.0, 11)
    zw = jax.vmap(lambda tt: interp(wheels + 16.0 * tt, x, z))(t)
    assert zw.shape == (11, 4)
    np.testing.assert_allclose(np.asarray(zw[3, 1]),
                               np.interp(2.2 + 16.0 * 0.3, x, np.asarray(z)), rtol=1e-4,
                               atol=1e-6)
    # ends clamp
    assert float(interp(x[0] - 5.0, x, z)) == float(z[0])
    assert float(interp(x[-1] + 5.0, x, z)) == float(z[-1])


def test_profile_at_convergence_orders():
    """On a sinusoid: linear interpolation error ~ dx^2 (peak 1 - cos(pi dx / wl) at the segment
    midpoints), Catmull-Rom cubic ~ dx^3."""
    wl = 1.0
    errs = {"linear": [], "cubic": []}
    hs = [0.1, 0.05, 0.025]
    with jax.enable_x64(True):
        xq = np.linspace(2.0, 18.0, 4001)
        exact = np.cos(2 * np.pi * xq / wl + 0.3)
        for h in hs:
            x = h * np.arange(int(round(20.0 / h)) + 1)
            z = np.cos(2 * np.pi * x / wl + 0.3)
            for method in errs:
                got = np.asarray(interp(xq, x, z, method=method))
                errs[method].append(np.max(np.abs(got - exact)))
        for h, e in zip(hs, errs["linear"], strict=True):
            np.testing.assert_allclose(e, 1 - np.cos(np.pi * h / wl), rtol=0.02)
    lin = np.log2(np.array(errs["linear"][:-1]) / np.array(errs["linear"][1:]))
    cub = np.log2(np.array(errs["cubic"][:-1]) / np.array(errs["cubic"][1:]))
    assert np.all(np.abs(lin - 2.0) < 0.1), lin
    assert np.all(np.abs(cub - 3.0) < 0.2), cub
    # cubic is C1: its slope is continuous across a node, the linear one jumps
    x = 0.1 * np.arange(200)
    z = gen(jax.random.PRNGKey(9), x, 1)
    node = jnp.float32(x[100])
    for method, continuous in (("cubic", True), ("linear", False)):
        d = jax.grad(lambda q, method=method: interp(q, x, z, method=method))
        left, right = float(d(node - 1e-3)), float(d(node + 1e-3))
        jump = abs(right - left) / (abs(left) + abs(right))
        assert (jump < 0.02) == continuous, (method, left, right)
    with pytest.raises(ValueError, match="linear.*cubic"):
        profile_at(1.0, x, z, method="spline")


def test_make_grid_covers_range():
    g = make_grid(-120.0, 222.2, 0.05)
    assert g[0] == -120.0 and g[-1] >= 222.2 and g[-1] - 222.2 < 0.05
    np.testing.assert_allclose(np.diff(g), 0.05, rtol=1e-9)


def test_params_module_and_config():
    p, resolved = from_config({})
    assert resolved == {"k": 0.25, "wavelength_min": 0.5, "wavelength_max": 50.0}
    assert isinstance(p, IrregularityParams)
    p2, _ = from_config({"wavelength_min": 1.0})
    assert p2.wavelength_min == 1.0 and p2.wavelength_max == 50.0
    x = 0.1 * np.arange(1000)
    key = jax.random.PRNGKey(0)
    np.testing.assert_array_equal(np.asarray(jax.jit(p2.generate)(key, x, 3)),
                                  np.asarray(gen(key, x, 3, 1.0, 50.0, 0.25)))
    assert float(p.variance(1)) == float(band_variance(1))
    with pytest.raises(ConfigError, match=r"irregularity\.seed.*allowed keys are: k, "
                                          r"wavelength_max, wavelength_min"):
        from_config({"seed": 1})
    # params are a pytree: vmap over k works
    ks = jnp.array([0.25, 1.0])
    zz = jax.jit(jax.vmap(lambda kk: IrregularityParams(k=kk).generate(key, x, 3)))(ks)
    np.testing.assert_allclose(np.asarray(zz[1]), 2.0 * np.asarray(zz[0]), rtol=1e-5,
                               atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(params=IrregularityParams(wavelength_min=60.0)),
         r"'irregularity\.wavelength_min' = 60 .*out of order.*wavelength_max = 50"),
        (dict(params=IrregularityParams(wavelength_min=-1.0)),
         r"'irregularity\.wavelength_min' = -1.0 .*> 0"),
        (dict(params=IrregularityParams(wavelength_max=0.0)),
         r"'irregularity\.wavelength_max' = 0.0 .*> 0"),
        (dict(params=IrregularityParams(k=0.0)), r"'irregularity\.k' = 0.0 .*> 0"),
        (dict(params=IrregularityParams(), x=0.3 * np.arange(1000)),
         r"'irregularity\.wavelength_min' = 0.5 .*dx = 0.3 m: allowed \[0.6, 50\)"),
        (dict(params=IrregularityParams(), x=0.1 * np.arange(300)),
         r"'irregularity\.wavelength_max' = 50 .*length 29.9 m: allowed \(0.5, 29.9\]"),
        (dict(params=IrregularityParams(), track_class=7),
         r"'scenario\.track_class' = 7 .*1\.\.6"),
        (dict(params=IrregularityParams(), track_class=[1, 6, 0]),
         r"'scenario\.track_class' = 0 .*1\.\.6"),
        (dict(params=IrregularityParams(), track_class=2.0), r"track_class.*integer in \[1, 6\]"),
        (dict(params=IrregularityParams(), x=np.r_[0.1 * np.arange(600), 61.0]),
         r"uniformly spaced"),
        (dict(params=IrregularityParams(), x=0.1 * np.arange(1000), xq_range=(-5.0, 50.0)),
         r"does not cover the wheel positions"),
    ],
)
def test_validation_errors(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        validate(**kwargs)


def test_validation_accepts_good_input():
    x = make_grid(-120.0, 230.0, 0.05)
    p = IrregularityParams()
    assert validate(p, x, 6, xq_range=(-120.0, 230.0)) is p
    validate(p, x, np.int64(3))
    validate(p, x, [1, 2, 3, 4, 5, 6])
    validate(p, x, jnp.arange(1, 7))
    validate(IrregularityParams(wavelength_min=0.1), x)  # exactly 2 dx is allowed
    validate(p, jnp.asarray(x, jnp.float32), 6)  # float32 rounding of the nodes is not an error
