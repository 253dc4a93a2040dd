"""Cost of K u for the order-N spectral element on the extruded layout (sem_extruded.py).

On ~20k-dof homogeneous boxes (a square section of square quads extruded along x), float32,
jit, one process: the extruded SEM kernel at N = 1, 2, 4 (its default unrolled D contractions
and its einsum variant), the generic order-N hex kernel of
sem.py on the same meshes (the same operator to round-off: tests/soil/test_soil_sem_extruded.py)
and today's hex8 operator of operator.py ("naive" and its default "auto" = grid layout) at
about the same number of dofs. Each case: one warm-up call (compilation), then 5 samples of
``--calls`` back-to-back calls; the median sample / calls is reported, per dof and per
element-node (N+1)^3 * elements. Also the bytes of the stored geometric factors.

Usage (writes benchmarks/results/sem_extruded.json):

    python benchmarks/bench_sem_extruded.py
    python benchmarks/bench_sem_extruded.py --calls 5   # quicker

The figures are indicative only when the machine is shared: the JSON records the load average
before and after and a note.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.fem import sem
from vtts_jax.soil.fem import sem_extruded as se
from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "sem_extruded.json"
LAM, MU = 2.0 * 2000.0 * 200.0**2, 2000.0 * 200.0**2  # [Pa]: cs = 200 m/s, cp = 2 cs


def box(n_sec: int, n_slabs: int, h: float = 1.0) -> ExtrudedMesh:
    """n_sec x n_sec square quads of size h [m] extruded over n_slabs slabs."""
    nodes, quads, mat = structured_section(
        np.linspace(0.0, n_sec * h, n_sec + 1), np.linspace(-n_sec * h, 0.0, n_sec + 1)
    )
    return ExtrudedMesh(section_nodes=nodes, section_quads=quads, section_material=mat,
                        x_nodes=np.linspace(0.0, n_slabs * h, n_slabs + 1),
                        material_names=("soil",))


def timed(fn, args, calls: int, samples: int = 5) -> float:
    """Median over ``samples`` of the wall time of ``calls`` back-to-back calls, per call [s]."""
    jax.block_until_ready(fn(*args))  # compile + warm-up
    out = []
    for _ in range(samples):
        t0 = time.perf_counter()
        for _ in range(calls):
            r = fn(*args)
        jax.block_until_ready(r)
        out.append((time.perf_counter() - t0) / calls)
    return float(np.median(out))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10)
    args = parser.parse_args()
    load0 = os.getloadavg()
    rng = np.random.default_rng(0)
    cases = []
    # (order, section quads per side, slabs): 6647 nodes (N = 1, 2), 7225 (N = 4)
    for n, n_sec, n_slabs in ((1, 16, 22), (2, 8, 11), (4, 4, 6)):
        mesh = box(n_sec, n_slabs, h=float(n))  # same physical size per order
        s = se.ExtrudedSem.from_extruded(mesh, n)
        g = se.geometry(s)
        nq = s.n_section_elements
        u = jnp.asarray(rng.normal(size=s.field_shape), jnp.float32)
        lam, mu = jnp.full(nq, LAM, jnp.float32), jnp.full(nq, MU, jnp.float32)
        f_ext = jax.jit(se.make_internal_force(s, jnp.float32, g))
        t_ext = timed(f_ext, (u, lam, mu), args.calls)
        f_ein = jax.jit(se.make_internal_force(s, jnp.float32, g, contraction="einsum"))
        t_ein = timed(f_ein, (u, lam, mu), args.calls)
        m = se.to_sem_mesh(s)
        gm = sem.geometry(m)
        n_el = m.n_elements
        f_gen = jax.jit(sem.make_internal_force(m, gm, jnp.float32))
        t_gen = timed(f_gen, (u.reshape(3, -1), jnp.full(n_el, LAM, jnp.float32),
                              jnp.full(n_el, MU, jnp.float32)), args.calls)
        dofs = s.n_dofs
        el_nodes = n_el * (n + 1) ** 3
        geo_ext = 4 * (g.ginv.size + g.wdet.size)  # float32 bytes as cast in the kernel
        geo_gen = 4 * (gm.ginv.size + gm.wdet.size)
        row = dict(order=n, section_elements=nq, slabs=s.n_slabs, elements_3d=n_el,
                   nodes=dofs // 3, dofs=dofs,
                   extruded_s=t_ext, extruded_ns_per_dof=1e9 * t_ext / dofs,
                   extruded_ns_per_element_node=1e9 * t_ext / el_nodes,
                   extruded_einsum_s=t_ein, extruded_einsum_ns_per_dof=1e9 * t_ein / dofs,
                   generic_s=t_gen, generic_ns_per_dof=1e9 * t_gen / dofs,
                   geometry_bytes_extruded=geo_ext, geometry_bytes_generic=geo_gen)
        cases.append(row)
        print(f"N={n} {nq} x {s.n_slabs} elements, {dofs} dofs: extruded "
              f"{row['extruded_ns_per_dof']:.0f} ns/dof ({row['extruded_ns_per_element_node']:.0f}"
              f" ns/element-node), einsum {row['extruded_einsum_ns_per_dof']:.0f} ns/dof, "
              f"generic {row['generic_ns_per_dof']:.0f} ns/dof; geometry "
              f"{geo_ext / 1e3:.0f} kB vs {geo_gen / 1e3:.0f} kB", flush=True)
    # today's hex8 (2x2x2 Gauss, 24x24 Ke per section quad) at the N = 1, 2 node count
    mesh = box(16, 22)
    nq = mesh.n_section_quads
    ke = op.section_stiffness(mesh, jnp.full(nq, LAM, jnp.float32), jnp.full(nq, MU, jnp.float32))
    u = jnp.asarray(rng.normal(size=mesh.field_shape), jnp.float32)
    hex8 = {}
    for layout in ("naive", "auto"):
        t = timed(jax.jit(op.make_internal_force(mesh, jnp.float32, layout)), (u, ke), args.calls)
        hex8[layout] = dict(s=t, ns_per_dof=1e9 * t / (3 * mesh.n_nodes))
        print(f"hex8 {layout}: {hex8[layout]['ns_per_dof']:.0f} ns/dof", flush=True)
    out = dict(
        note=("indicative only: shared 2-core CPU, a CI test run was going on at the same "
              "time (see load averages); one run, median of 5 samples of --calls calls after "
              "a warm-up; float32, jit"),
        command="python benchmarks/bench_sem_extruded.py",
        host=platform.node(), cpus=os.cpu_count(), jax=jax.__version__,
        backend=jax.default_backend(), load_average_before=load0,
        load_average_after=os.getloadavg(), calls_per_sample=args.calls,
        sem=cases, hex8_same_nodes_as_n2=dict(elements=mesh.n_elements,
                                              dofs=3 * mesh.n_nodes, **hex8),
    )
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
