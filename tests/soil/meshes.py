"""Small meshes and materials shared by the soil tests (plain builders: each test module makes
what it needs; the expensive shared models are fixtures in tests/conftest.py)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section


def lame(e, nu):
    return e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))


def distorted_mesh(ny=3, nz=3, nx=3, seed=0, amp=0.25, n_mat=2):
    """A small box section with randomly moved interior nodes and mixed materials."""
    rng = np.random.default_rng(seed)
    nodes, quads, mat = structured_section(
        np.linspace(-1.5, 1.5, ny + 1), np.linspace(-3, 0, nz + 1)
    )
    y, z = nodes[:, 0], nodes[:, 1]
    interior = (np.abs(y) < 1.5 - 1e-9) & (z > -3 + 1e-9) & (z < -1e-9)
    nodes = nodes.copy()
    nodes[interior] += amp * rng.uniform(-1, 1, size=(interior.sum(), 2))
    mat = rng.integers(0, n_mat, size=mat.shape)
    return ExtrudedMesh(
        section_nodes=nodes,
        section_quads=quads,
        section_material=mat,
        x_nodes=np.linspace(0.0, 0.8 * nx, nx + 1),
        material_names=tuple(f"m{i}" for i in range(n_mat)),
    )


def material_lame(mesh, e=(1e8, 3e9), nu=(0.3, 0.2)):
    lam, mu = lame(np.asarray(e), np.asarray(nu))
    return lam[mesh.section_material], mu[mesh.section_material]


def dense_k(mesh, ke):
    """Assemble the global stiffness (3 n_nodes)^2 from mesh.hexahedra(); dof = 3*node + c."""
    ke = np.asarray(ke, dtype=np.float64)
    hexes = mesh.hexahedra()
    nq = mesh.n_section_quads
    k = np.zeros((3 * mesh.n_nodes, 3 * mesh.n_nodes))
    for e, h in enumerate(hexes):
        dofs = (3 * h[:, None] + np.arange(3)[None, :]).ravel()
        k[np.ix_(dofs, dofs)] += ke[e % nq]
    return k


def apply_dense(mesh, k, u_field):
    return mesh.flat_to_field((k @ mesh.field_to_flat(u_field).ravel()).reshape(-1, 3))


def mixed_mesh(seed=0, n_mat=3, rotate_start=True, half=False):
    """A non-uniform tensor grid of rectangles (graded y and z spacing) with a patch of moved
    nodes in the middle (non-box quads), three materials, and quads whose node lists start at
    different corners (the grid layout must find each quad's corner order itself)."""
    rng = np.random.default_rng(seed)
    y_edges = np.array([0.0, 0.7, 1.5, 2.0, 2.4, 3.3]) if half else np.array(
        [-2.5, -1.6, -0.9, -0.4, 0.0, 0.5, 1.2, 2.5]
    )
    z_edges = np.array([-4.0, -2.8, -2.0, -1.1, -0.5, 0.0])
    nodes, quads, mat = structured_section(y_edges, z_edges)
    nodes = nodes.copy()
    # move two interior nodes: the 8 quads around them are no longer boxes
    ny = len(y_edges)
    for iy, iz in ((2, 2), (3, 3)):
        nodes[iz * ny + iy] += rng.uniform(-0.15, 0.15, size=2)
    if rotate_start:
        shift = rng.integers(0, 4, size=len(quads))
        quads = np.stack([np.roll(q, -s) for q, s in zip(quads, shift, strict=True)])
    mat = rng.integers(0, n_mat, size=mat.shape).ravel()
    return ExtrudedMesh(nodes, quads, mat, np.linspace(0.0, 2.4, 4),
                        tuple(f"m{i}" for i in range(n_mat)), symmetric_y0=half)


def lame_q(mesh):
    lam, mu = lame(np.array([1e8, 3e9, 4e8]), np.array([0.3, 0.2, 0.45]))
    return jnp.asarray(lam[mesh.section_material]), jnp.asarray(mu[mesh.section_material])


def small_tunnel_cfg(**tables):
    """20 x 20 x 15 m box, tunnel at 6.5 m, an interface crossing the tunnel (6 m) and one
    crossing the O-grid block below it (10 m)."""
    cfg = {
        "domain": {"length_x": 6.0, "width_y": 20.0, "depth": 15.0},
        "absorbing": {"thickness": 2.0},
        "tunnel": {"centre_depth": 6.5},
        "mesh": {"fmax_hz": 20.0},
        "layers": [
            {"top": 0.0, "bottom": 6.0, "material": "soil_8_12m"},
            {"top": 6.0, "bottom": 10.0, "material": "soil_12_16m"},
            {"top": 10.0, "bottom": 15.0, "material": "soil_16_36m"},
        ],
    }
    for name, table in tables.items():
        cfg.setdefault(name, {}).update(table)
    return cfg
