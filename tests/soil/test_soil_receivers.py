"""Receivers: point location, trilinear interpolation, refusal of points outside the model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.soil.mesh.receivers import line_receivers, locate_points
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh, structured_section


def distorted_mesh(seed=0, hole=False):
    """A 6 x 4 section with randomly moved interior nodes (still valid quads), 5 x-slabs."""
    nodes, quads, mat = structured_section(np.linspace(-3, 3, 7), np.linspace(-4, 0, 5))
    rng = np.random.default_rng(seed)
    interior = (np.abs(nodes[:, 0]) < 3 - 1e-9) & (nodes[:, 1] > -4 + 1e-9) & (nodes[:, 1] < -1e-9)
    nodes = nodes.copy()
    nodes[interior] += rng.uniform(-0.25, 0.25, size=(interior.sum(), 2))
    keep = np.ones(len(quads), bool)
    if hole:  # remove one quad: a cavity (like the air inside a tunnel)
        keep[3 * 6 + 2] = False
    return ExtrudedMesh(
        section_nodes=nodes,
        section_quads=quads[keep],
        section_material=mat[keep],
        x_nodes=np.linspace(0.0, 2.5, 6),
        material_names=("soil",),
    )


def test_linear_field_is_reproduced_exactly():
    mesh = distorted_mesh()
    rng = np.random.default_rng(1)
    pts = np.column_stack(
        [rng.uniform(0, 2.5, 40), rng.uniform(-3, 3, 40), rng.uniform(-4, 0, 40)]
    )
    a = rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    xyz = mesh.nodes()
    field = mesh.flat_to_field(xyz @ a.T + b)  # u(x) = A x + b at the nodes
    with jax.enable_x64(True):
        pw = locate_points(mesh, pts)
        got = np.asarray(pw.sample(jnp.asarray(field)))
    np.testing.assert_allclose(got, pts @ a.T + b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(pw.weights).sum(axis=1), 1.0, atol=1e-12)
    assert np.all(np.asarray(pw.weights) >= -1e-12)


def test_nodes_and_faces_are_found():
    mesh = box_mesh(4.0, 4.0, 3.0, 1.0)
    pts = np.array([[0.0, -2.0, -3.0], [4.0, 2.0, 0.0], [2.0, 0.0, -1.0], [1.5, 0.5, 0.0]])
    pw = locate_points(mesh, pts)
    field = mesh.flat_to_field(mesh.nodes())  # u = x
    np.testing.assert_allclose(np.asarray(pw.sample(jnp.asarray(field))), pts, atol=1e-5)


@pytest.mark.parametrize(
    "point", [(5.0, 0.0, -1.0), (1.0, 2.5, -1.0), (1.0, 0.0, 0.5), (1.0, 0.0, -3.2), (-0.1, 0, 0)]
)
def test_point_outside_is_refused_naming_key_and_bounds(point):
    mesh = box_mesh(4.0, 4.0, 3.0, 1.0)
    with pytest.raises(ConfigError, match=r"receivers\[1\].*outside the model.*x in \[0, 4\]"):
        locate_points(mesh, np.array([[1.0, 0.0, -1.0], point]), ["receivers[0]", "receivers[1]"])


def test_point_in_a_cavity_is_refused():
    mesh = distorted_mesh(hole=True)
    quad = np.arange(24).reshape(4, 6)[3, 2]
    centre = structured_section(np.linspace(-3, 3, 7), np.linspace(-4, 0, 5))[0][
        structured_section(np.linspace(-3, 3, 7), np.linspace(-4, 0, 5))[1][quad]
    ].mean(axis=0)
    # the cell's centre moved a little with the distortion but stays inside the removed quad
    with pytest.raises(ConfigError, match="not inside any element"):
        locate_points(mesh, np.array([[1.0, *centre]]), ["receivers[0]"])


def test_line_receivers():
    pts = line_receivers((1.0, 0.0, 0.0), (1.0, 10.0, 0.0), 6)
    np.testing.assert_allclose(pts[:, 1], [0, 2, 4, 6, 8, 10])
