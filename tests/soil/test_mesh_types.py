import numpy as np

from vtts_jax.soil.mesh.types import box_mesh


def test_box_mesh_sizes_and_orientation():
    m = box_mesh(4.0, 3.0, 2.0, 1.0)
    assert (m.n_x_nodes, m.n_section_nodes, m.n_section_quads) == (5, 12, 6)
    assert m.n_elements == 24 and m.n_nodes == 60
    xyz = m.nodes()
    hexes = m.hexahedra()
    # positive Jacobian: (p1 - p0) x (p3 - p0) . (p4 - p0) > 0 for every hex (VTK order)
    p = xyz[hexes]
    vol = np.einsum("ni,ni->n", np.cross(p[:, 1] - p[:, 0], p[:, 3] - p[:, 0]), p[:, 4] - p[:, 0])
    assert np.all(vol > 0)
    f = np.random.default_rng(0).normal(size=m.field_shape)
    np.testing.assert_array_equal(m.flat_to_field(m.field_to_flat(f)), f)
    assert np.allclose(xyz[m.node_id(2, m.node_sets["surface"]), 2], 0.0)
