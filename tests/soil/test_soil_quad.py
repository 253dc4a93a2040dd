"""The section quad's geometry (vtts_jax/soil/mesh/quad.py) against closed forms."""

import math

import numpy as np
import pytest

from vtts_jax.soil.fem import hex8
from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.types import box_mesh

ANGLE = math.radians(60.0)
# counter-clockwise parallelogram: sides 2 (along y) and 1 at 60 degrees, area 2 sin 60
PARALLELOGRAM = np.array([[0.0, 0.0], [2.0, 0.0], [2.0 + math.cos(ANGLE), math.sin(ANGLE)],
                          [math.cos(ANGLE), math.sin(ANGLE)]])
# counter-clockwise isosceles trapezoid: bases 4 (z = 0) and 2 (z = 2), height 2, area 6
TRAPEZOID = np.array([[0.0, 0.0], [4.0, 0.0], [3.0, 2.0], [1.0, 2.0]])
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def test_signed_area_of_square_trapezoid_and_clockwise_quad():
    assert quad.signed_area2(SQUARE[None]) == pytest.approx([2.0], abs=1e-15)
    assert quad.signed_area2(TRAPEZOID[None]) == pytest.approx([12.0], abs=1e-14)
    # clockwise: the same area with a negative sign; polygon_area drops the sign
    assert quad.signed_area2(SQUARE[None, ::-1]) == pytest.approx([-2.0], abs=1e-15)
    assert quad.polygon_area(SQUARE[::-1]) == pytest.approx(1.0, abs=1e-15)
    # several quads at once, one value each
    both = quad.signed_area2(np.stack([SQUARE, TRAPEZOID[::-1]]))
    assert both.shape == (2,) and both == pytest.approx([2.0, -12.0], abs=1e-14)


def test_polygon_area_of_a_pentagon():
    # the clipped cells of the interface report have five vertices: a 2 x 1 box under a roof
    house = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 2.0], [0.0, 1.0]])
    assert quad.polygon_area(house) == pytest.approx(3.0, abs=1e-15)
    assert quad.polygon_area(house[::-1]) == pytest.approx(3.0, abs=1e-15)


def test_edge_lengths_and_corner_angles():
    rect = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [0.0, 1.0]])
    assert quad.edge_lengths(rect[None])[0] == pytest.approx([3.0, 1.0, 3.0, 1.0], abs=1e-15)
    assert quad.edge_lengths(PARALLELOGRAM[None])[0] == pytest.approx([2.0, 1.0, 2.0, 1.0])
    assert quad.corner_angles(rect[None])[0] == pytest.approx([90.0] * 4)
    assert quad.corner_angles(PARALLELOGRAM[None])[0] == pytest.approx([60.0, 120.0, 60.0, 120.0])


def test_scaled_jacobian_rectangle_and_parallelogram():
    rect = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [0.0, 1.0]])
    assert quad.scaled_jacobian(rect[None])[0] == pytest.approx([1.0] * 4, abs=1e-15)
    # every corner of a parallelogram has sin(angle) (sin 60 = sin 120)
    sj = quad.scaled_jacobian(PARALLELOGRAM[None])
    assert sj.shape == (1, 4) and sj[0] == pytest.approx([math.sin(ANGLE)] * 4, abs=1e-15)
    # clockwise: negative, unless only the shape is judged
    cw = PARALLELOGRAM[None, ::-1]
    assert quad.scaled_jacobian(cw)[0] == pytest.approx([-math.sin(ANGLE)] * 4, abs=1e-15)
    assert quad.scaled_jacobian(cw, orientation_free=True)[0] == pytest.approx(
        [math.sin(ANGLE)] * 4, abs=1e-15)


def test_shape_functions_and_jacobian():
    n = quad.shape_functions(0.3, -0.7)
    assert n.sum() == pytest.approx(1.0, abs=1e-15)
    for k in range(4):  # N_k is 1 at its own corner and 0 at the others
        assert quad.shape_functions(quad.QUAD_ETA[k], quad.QUAD_ZETA[k]) == pytest.approx(
            np.eye(4)[k], abs=1e-15)
    # a parallelogram's map is affine: J rows are half the edge vectors from node 0, anywhere
    jac, dn = quad.jacobian(PARALLELOGRAM[None], 0.3, -0.7)
    assert jac.shape == (1, 2, 2) and dn.shape == (2, 4)
    expected = np.array([[1.0, 0.0], [math.cos(ANGLE) / 2, math.sin(ANGLE) / 2]])
    np.testing.assert_allclose(jac[0], expected, atol=1e-15)
    assert np.linalg.det(jac[0]) == pytest.approx(2.0 * math.sin(ANGLE) / 4, rel=1e-14)


def test_shape_integrals_parallelogram_quarters():
    area = 2.0 * math.sin(ANGLE)
    shares = quad.shape_integrals(PARALLELOGRAM[None])
    assert shares.shape == (1, 4)
    assert shares[0] == pytest.approx([area / 4] * 4, rel=1e-14)
    # signed like det J: a clockwise parallelogram gives minus a quarter each
    assert quad.shape_integrals(PARALLELOGRAM[None, ::-1])[0] == pytest.approx(
        [-area / 4] * 4, rel=1e-14)


def test_shape_integrals_general_quad():
    # the trapezoid: by symmetry s0 = s1 = a, s2 = s3 = b; the sum is the area 6 and
    # sum_k s_k z_k = int z dA = area * centroid height 8/9 = 16/3, so a = 5/3, b = 4/3
    shares = quad.shape_integrals(TRAPEZOID[None])[0]
    assert shares == pytest.approx([5 / 3, 5 / 3, 4 / 3, 4 / 3], rel=1e-14)
    # a convex quad with no symmetry: the row sum is its area 4.375 (shoelace by hand), and
    # since sum_k N_k y_k = y, the first moments are the polygon's (centroid formula)
    general = np.array([[0.0, 0.0], [3.0, 0.0], [2.5, 2.0], [0.5, 1.5]])
    shares = quad.shape_integrals(general[None])[0]
    assert shares.sum() == pytest.approx(4.375, rel=1e-14)
    y, z = general[:, 0], general[:, 1]
    cross = y * np.roll(z, -1) - np.roll(y, -1) * z
    moment_y = np.sum((y + np.roll(y, -1)) * cross) / 6.0
    moment_z = np.sum((z + np.roll(z, -1)) * cross) / 6.0
    assert shares @ y == pytest.approx(moment_y, rel=1e-14)
    assert shares @ z == pytest.approx(moment_z, rel=1e-14)


def test_hex8_wrappers_take_a_mesh():
    mesh = box_mesh(2.0, 3.0, 2.0, 0.5)
    assert hex8.quad_areas(mesh) == pytest.approx(np.full(mesh.n_section_quads, 0.25))
    assert hex8.quad_node_shares(mesh) == pytest.approx(
        np.full((mesh.n_section_quads, 4), 0.0625))
