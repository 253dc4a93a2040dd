import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.fem.materials import (
    MATERIAL_KEYS,
    PAPER_MATERIALS,
    MaterialTable,
    e_nu_from_velocities,
    rayleigh_coefficients,
    rayleigh_damping_ratio,
    wave_speeds_from_dict,
)


def test_paper_wave_speeds_closed_form():
    with jax.enable_x64(True):
        t = MaterialTable.from_dicts(PAPER_MATERIALS, dtype=jnp.float64)
        cp, cs = (np.asarray(v) for v in t.wave_speeds())
    i = t.index("soil_12_16m")
    # cs = sqrt(E / (2 (1 + nu) rho)) for Table 3, layer 12-16 m: 388e6 / 2.6 / 1900
    assert cs[i] == pytest.approx(np.sqrt(388e6 / 2.6 / 1900), rel=1e-12)
    assert cs[i] == pytest.approx(280.25, abs=0.01)
    assert cs[t.index("soil_8_12m")] == pytest.approx(204.87, abs=0.01)
    # cp / cs = sqrt(2 (1 - nu) / (1 - 2 nu))
    for k, name in enumerate(t.names):
        nu = PAPER_MATERIALS[name]["poisson_ratio"]
        assert cp[k] / cs[k] == pytest.approx(np.sqrt(2 * (1 - nu) / (1 - 2 * nu)), rel=1e-12)
        assert (cp[k], cs[k]) == pytest.approx(wave_speeds_from_dict(PAPER_MATERIALS[name]))


def test_lame_closed_form():
    t = MaterialTable.from_dicts({"a": dict(density=2000.0, youngs_modulus=2.5e8,
                                            poisson_ratio=0.25, damping_ratio=0.0)})
    lam, mu = t.lame()
    # nu = 1/4 gives lam = mu = E / 2.5
    assert float(mu[0]) == pytest.approx(1e8, rel=1e-6)
    assert float(lam[0]) == pytest.approx(1e8, rel=1e-6)


def test_from_velocities_roundtrip_and_mfs_case():
    with jax.enable_x64(True):
        t = MaterialTable.from_velocities(["mfs"], [468.0], [250.0], [1900.0], [0.04],
                                          dtype=jnp.float64)
        cp, cs = t.wave_speeds()
        assert float(cp[0]) == pytest.approx(468.0, rel=1e-12)
        assert float(cs[0]) == pytest.approx(250.0, rel=1e-12)
        e, nu = e_nu_from_velocities(468.0, 250.0, 1900.0)
        assert float(t.youngs_modulus[0]) == pytest.approx(e, rel=1e-12)
        assert float(t.poisson_ratio[0]) == pytest.approx(nu, rel=1e-12)
        # mu = rho cs^2
        assert float(t.lame()[1][0]) == pytest.approx(1900 * 250.0**2, rel=1e-12)


def test_table_is_a_differentiable_pytree():
    with jax.enable_x64(True):
        t = MaterialTable.from_dicts(PAPER_MATERIALS, dtype=jnp.float64)
        leaves = jax.tree_util.tree_leaves(t)
        assert len(leaves) == 4

        def cs0(table):
            return table.wave_speeds()[1][0]

        g = jax.grad(cs0)(t)
        m = PAPER_MATERIALS["soil_0_8m"]
        c = np.sqrt(m["youngs_modulus"] / (2 * (1 + m["poisson_ratio"])) / m["density"])
        # d cs / d E = cs / (2 E); d cs / d rho = -cs / (2 rho)
        assert float(g.youngs_modulus[0]) == pytest.approx(c / (2 * m["youngs_modulus"]))
        assert float(g.density[0]) == pytest.approx(-c / (2 * m["density"]))
        assert float(g.youngs_modulus[1]) == 0.0
        # jit with the table as an argument (names static)
        assert float(jax.jit(cs0)(t)) == pytest.approx(c)
    assert t.to_dicts()["lining"] == {k: PAPER_MATERIALS["lining"][k] for k in MATERIAL_KEYS}


def test_shape_check():
    with pytest.raises(ValueError, match="shape"):
        MaterialTable(jnp.ones(2), jnp.ones(2), jnp.ones(2), jnp.ones(3), names=("a", "b"))


def test_rayleigh_coefficients_hit_xi_at_both_frequencies():
    with jax.enable_x64(True):
        xi = jnp.array([0.02, 0.04])
        a, b = rayleigh_coefficients(xi, 2.0, 40.0)
        for f in (2.0, 40.0):
            np.testing.assert_allclose(rayleigh_damping_ratio(a, b, f), xi, rtol=1e-12)
        # minimum 2 xi sqrt(w1 w2) / (w1 + w2) at sqrt(f1 f2)
        fm = np.sqrt(80.0)
        np.testing.assert_allclose(rayleigh_damping_ratio(a, b, fm),
                                   xi * 2 * np.sqrt(80.0) / 42.0, rtol=1e-12)
        assert np.all(rayleigh_damping_ratio(a, b, 10.0) < xi)
        assert np.all(rayleigh_damping_ratio(a, b, 80.0) > xi)
        # alpha = 2 xi w1 w2 / (w1 + w2), beta = 2 xi / (w1 + w2)
        w1, w2 = 2 * np.pi * 2.0, 2 * np.pi * 40.0
        np.testing.assert_allclose(a, 2 * np.asarray(xi) * w1 * w2 / (w1 + w2), rtol=1e-12)
        np.testing.assert_allclose(b, 2 * np.asarray(xi) / (w1 + w2), rtol=1e-12)
