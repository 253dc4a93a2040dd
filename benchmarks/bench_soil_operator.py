"""Benchmark of the matrix-free hex8 operator K u on the paper's full-size model.

Each (mesh, layout) case runs in its own subprocess so its peak memory (ru_maxrss) and compile
time are its own. A case builds the mesh and Ke, jit-compiles ``inner`` explicit-like updates
``u <- u - c K u`` in a ``fori_loop`` (as the solver's chunked scan does, so temporary buffers are
reused between steps), and times ``repeats`` calls after compilation. Reported: median and
min wall time per step, CPU time per step (all threads of the case's process), million element
updates per second (MEU/s = elements / median wall time per step), compile time, peak RSS, and
each layout's ratio to the naive one from the same run.

Usage (results also go to benchmarks/results/bench_soil_operator.json):

    python benchmarks/bench_soil_operator.py                      # paper mesh + 100x70 box
    python benchmarks/bench_soil_operator.py --mesh box --layouts naive grouped --repeats 10
    python benchmarks/bench_soil_operator.py --small               # quick smoke run

The machine may be shared: look at the load average printed with the results.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "bench_soil_operator.json"


def build_mesh(kind: str, small: bool):
    """(mesh, lam_q, mu_q) for 'paper' (configs/paper/h13.toml) or 'box' (100x100x70, 5 layers)."""
    import numpy as np

    if kind == "paper":
        import warnings

        from paper_hex8 import load_config

        from vtts_jax.soil.mesh.build import build_mesh as build
        from vtts_jax.soil.mesh.config import parse_geometry

        cfg = load_config("configs/paper/h13.toml")  # the paper's hex8 mesh
        if small:
            cfg["domain"].update(length_x=12.0, width_y=30.0, depth=25.0)
            cfg["absorbing"] = {"thickness": 2.0}
            cfg["mesh"]["fmax_hz"] = 20.0
            cfg["layers"] = [dict(cfg["layers"][0], bottom=25.0)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh, mats, _ = build(parse_geometry(cfg))
        lam, mu = (np.asarray(a) for a in mats.lame())
        return mesh, lam[mesh.section_material], mu[mesh.section_material]
    from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section

    n = (10, 30, 20) if small else (100, 100, 70)
    y = np.linspace(-n[1] / 2, n[1] / 2, n[1] + 1)
    z = np.linspace(-n[2], 0.0, n[2] + 1)
    zc = 0.5 * (z[1:] + z[:-1])
    layer = np.minimum(np.digitize(-zc, [8.0, 12.0, 16.0, 36.0]), 4)
    material = np.repeat(layer[:, None], n[1], axis=1)
    nodes, quads, mat = structured_section(y, z, material)
    mesh = ExtrudedMesh(nodes, quads, mat, np.linspace(0.0, n[0], n[0] + 1),
                        tuple(f"layer{i}" for i in range(5)))
    e = np.array([168e6, 207e6, 388e6, 592e6, 828e6])
    nu = np.array([0.35, 0.37, 0.30, 0.37, 0.30])
    lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
    return mesh, lam[mat], mu[mat]


def run_case(args) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from vtts_jax.soil.fem import operator as op

    t0 = time.perf_counter()
    mesh, lam_q, mu_q = build_mesh(args.mesh, args.small)
    ke = op.section_stiffness(mesh, jnp.asarray(lam_q, jnp.float32), jnp.asarray(mu_q, jnp.float32))
    ke = jax.block_until_ready(ke)
    setup_s = time.perf_counter() - t0
    f = op.make_internal_force(mesh, dtype=jnp.float32, layout=args.layout)
    # a stable explicit-like update keeps u bounded, like the solver's inner loop
    c = jnp.float32(1e-12)

    @jax.jit
    def steps(u, ke):
        return jax.lax.fori_loop(0, args.inner, lambda i, u: u - c * f(u, ke), u)

    u0 = jax.random.normal(jax.random.PRNGKey(0), mesh.field_shape, jnp.float32)
    t0 = time.perf_counter()
    compiled = steps.lower(u0, ke).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(u0, ke))
    times, cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(compiled(out, ke))
        times.append((time.perf_counter() - t0) / args.inner)
        cpu.append((time.process_time() - c0) / args.inner)
    # correctness guard against the naive layout on the same data (one step)
    ref = jax.jit(op.make_internal_force(mesh, layout="naive"))(u0, ke)
    got = jax.jit(f)(u0, ke)
    rel = float(jnp.max(jnp.abs(got - ref)) / jnp.max(jnp.abs(ref)))
    med = float(np.median(times))
    return {
        "mesh": args.mesh,
        "layout": args.layout,
        "n_elements": mesh.n_elements,
        "n_unknowns": 3 * mesh.n_nodes,
        "n_section_quads": mesh.n_section_quads,
        "steps_timed": args.repeats * args.inner,
        "ms_per_step_median": 1e3 * med,
        "ms_per_step_min": 1e3 * float(np.min(times)),
        # CPU seconds of this process (all threads) per step: robust to other users' load
        "cpu_ms_per_step_median": 1e3 * float(np.median(cpu)),
        "meu_per_s_median": mesh.n_elements / med / 1e6,
        "meu_per_s_best": mesh.n_elements / float(np.min(times)) / 1e6,
        "compile_s": compile_s,
        "setup_s": setup_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "max_rel_diff_vs_naive": rel,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def run_ablation(args) -> dict:
    """Where the naive step's time goes: the same pipeline with parts replaced by cheap stand-ins.

    "no matmul" replaces the batched 24x24 product by a scaling, "no gather" builds the element
    columns from the first nq section nodes by broadcasting, "no scatter" replaces the
    segment-sum by a strided slice; the variants run interleaved in one process and report
    CPU time per step (all threads), which other users' load inflates less than wall time.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    from vtts_jax.soil.fem import operator as op

    mesh, lam_q, mu_q = build_mesh(args.mesh, args.small)
    ke = op.section_stiffness(mesh, jnp.asarray(lam_q, jnp.float32), jnp.asarray(mu_q, jnp.float32))
    n2, nq, nxn = mesh.n_section_nodes, mesh.n_section_quads, mesh.n_x_nodes
    quads = jnp.asarray(mesh.section_quads, jnp.int32)
    seg = jnp.asarray(np.asarray(mesh.section_quads).ravel(), jnp.int32)
    if nq > n2:
        raise SystemExit("ablation needs n_section_quads <= n_section_nodes")

    def make(gather=True, matmul=True, scatter=True):
        def f(u):
            ug = u[:, quads, :] if gather else jnp.broadcast_to(u[:, :nq, None, :], (3, nq, 4, nxn))
            ue = jnp.stack([ug[..., :-1], ug[..., 1:]], axis=0)
            ue = jnp.transpose(ue, (2, 0, 3, 1, 4)).reshape(nq, 24, -1)
            fe = jnp.einsum("qab,qbi->qai", ke, ue) if matmul else ue * 1e3
            fe = fe.reshape(nq, 2, 4, 3, -1)
            fn = jnp.pad(fe[:, 0], ((0, 0), (0, 0), (0, 0), (0, 1))) + jnp.pad(
                fe[:, 1], ((0, 0), (0, 0), (0, 0), (1, 0))
            )
            rows = fn.reshape(nq * 4, 3, -1)
            if scatter:
                out = jax.ops.segment_sum(rows, seg, num_segments=n2)
            else:
                out = jnp.pad(rows[::4], ((0, n2 - nq), (0, 0), (0, 0)))
            return jnp.transpose(out, (1, 0, 2))

        return f

    variants = {
        "full step": make(),
        "no gather": make(gather=False),
        "no matmul": make(matmul=False),
        "no scatter": make(scatter=False),
        "matmul only": make(False, True, False),
        "gather only": make(True, False, False),
        "scatter only": make(False, False, True),
        "data movement only": make(False, False, False),
    }
    c = jnp.float32(1e-12)
    u0 = jax.random.normal(jax.random.PRNGKey(0), mesh.field_shape, jnp.float32)
    runs = {}
    for name, fn in variants.items():
        def run(u, fn=fn):
            return jax.lax.fori_loop(0, args.inner, lambda i, u: u - c * fn(u), u)

        run = jax.jit(run)
        jax.block_until_ready(run(u0))
        runs[name] = run
    cpu = {k: [] for k in runs}
    for _ in range(args.repeats):
        for name, run in runs.items():
            c0 = time.process_time()
            jax.block_until_ready(run(u0))
            cpu[name].append((time.process_time() - c0) / args.inner)
    return {
        "mesh": args.mesh,
        "n_elements": mesh.n_elements,
        "cpu_ms_per_step_median": {k: 1e3 * float(np.median(v)) for k, v in cpu.items()},
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def run_stable_dt(args) -> dict:
    """Rigorous element bound of the stable step against power iteration on the assembled K."""
    import jax.numpy as jnp
    import numpy as np

    from vtts_jax.soil.fem import operator as op

    mesh, lam_q, mu_q = build_mesh(args.mesh, args.small)
    rho_q = _densities(args)
    out = {"mesh": args.mesh, "n_iter": args.power_iter, "rows": []}
    for form in ("incompatible", "full"):
        ke = op.section_stiffness(
            mesh, jnp.asarray(lam_q, jnp.float32), jnp.asarray(mu_q, jnp.float32), form
        )
        mass = op.lumped_mass(mesh, jnp.asarray(rho_q, jnp.float32))
        w_el = op.element_omega_max(mesh, ke, mass, rho_q)
        dt_rho = float(2.0 / w_el.max())
        dt_vol = op.stable_time_step(mesh, ke, mass)
        w_pow = op.power_iteration_omega_max(mesh, ke, mass, n_iter=args.power_iter)
        crit = int(mesh.section_material[int(np.argmax(w_el))])
        out["rows"].append({
            "formulation": form,
            "dt_bound_rho_split_s": dt_rho,
            "dt_bound_volume_split_s": dt_vol,
            "dt_power_iteration_s": 2.0 / w_pow,
            "bound_over_power": dt_rho * w_pow / 2.0,
            "governing_material": mesh.material_names[crit],
        })
    return out


def _densities(args):
    """Per-quad density [kg/m^3] of the benchmark meshes (as build_mesh's materials)."""
    import numpy as np

    if args.mesh == "paper":
        import warnings

        from paper_hex8 import load_config

        from vtts_jax.soil.mesh.build import build_mesh as build
        from vtts_jax.soil.mesh.config import parse_geometry

        cfg = load_config("configs/paper/h13.toml")  # the paper's hex8 mesh
        if args.small:
            raise SystemExit("--stable-dt uses the full paper mesh")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh, mats, _ = build(parse_geometry(cfg))
        return np.asarray(mats.density)[mesh.section_material]
    mesh, _, _ = build_mesh(args.mesh, args.small)
    return np.array([1600.0, 1800.0, 1900.0, 2000.0, 2100.0])[mesh.section_material]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mesh", nargs="+", default=["paper", "box"], choices=["paper", "box"])
    p.add_argument("--layouts", nargs="+", default=["naive", "grid"])
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--inner", type=int, default=25,
                   help="steps per timed call (fori_loop); the grid layout's blocks are "
                   "computed once per call, as once per chunk in the solver")
    p.add_argument("--small", action="store_true", help="small meshes (smoke test)")
    p.add_argument("--ablation", action="store_true",
                   help="time the naive step with parts replaced (where the time goes)")
    p.add_argument("--stable-dt", action="store_true",
                   help="element bound of the stable step vs power iteration")
    p.add_argument("--power-iter", type=int, default=400)
    p.add_argument("--case", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--layout", help=argparse.SUPPRESS)
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args()
    if args.case:
        args.mesh = args.mesh[0]
        print(json.dumps(run_case(args)))
        return
    if args.stable_dt:
        args.mesh = args.mesh[0]
        res = run_stable_dt(args)
        for r in res["rows"]:
            print(
                f"{r['formulation']:12s} bound (rho) {r['dt_bound_rho_split_s']:.4e} s, "
                f"(volume) {r['dt_bound_volume_split_s']:.4e} s, power iteration "
                f"{r['dt_power_iteration_s']:.4e} s, ratio {r['bound_over_power']:.3f}, "
                f"governing {r['governing_material']}"
            )
        out = args.out.with_name(args.out.stem + "_stable_dt.json")
        from vtts_jax.io import write_json

        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(out, {"command": " ".join(sys.argv), **res})
        print(f"wrote {out}")
        return
    if args.ablation:
        args.mesh = args.mesh[0]
        res = run_ablation(args)
        for k, v in res["cpu_ms_per_step_median"].items():
            print(f"{k:20s} {v:8.2f} CPU ms/step")
        out = args.out.with_name(args.out.stem + "_ablation.json")
        from vtts_jax.io import write_json

        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(out, {"command": " ".join(sys.argv), "load_avg": os.getloadavg(), **res})
        print(f"wrote {out}")
        return
    results = []
    for mesh in args.mesh:
        for layout in args.layouts:
            cmd = [sys.executable, __file__, "--case", "--mesh", mesh, "--layout", layout,
                   "--repeats", str(args.repeats), "--inner", str(args.inner)]
            if args.small:
                cmd.append("--small")
            load = os.getloadavg()[0]
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            if res.returncode != 0:
                print(res.stderr, file=sys.stderr)
                raise SystemExit(f"case {mesh}/{layout} failed")
            r = json.loads(res.stdout.strip().splitlines()[-1])
            r["load_avg_1min_before"] = load
            results.append(r)
            print(
                f"{mesh:6s} {layout:8s} {r['ms_per_step_median']:8.2f} ms/step (min "
                f"{r['ms_per_step_min']:.2f}, cpu {r['cpu_ms_per_step_median']:.2f})  "
                f"{r['meu_per_s_median']:6.2f} MEU/s  compile "
                f"{r['compile_s']:.2f} s  peak {r['peak_rss_mb']:.0f} MB  "
                f"rel.diff {r['max_rel_diff_vs_naive']:.1e}  load {load:.1f}",
                flush=True,
            )
    for r in results:
        base = [b for b in results if b["mesh"] == r["mesh"] and b["layout"] == "naive"]
        if base:
            r["speedup_vs_naive_median"] = base[0]["ms_per_step_median"] / r["ms_per_step_median"]
    for r in results:
        if "speedup_vs_naive_median" in r:
            print(f"{r['mesh']:6s} {r['layout']:8s} speed-up vs naive "
                  f"{r['speedup_vs_naive_median']:.2f}x")
    import jax

    meta = {
        "command": " ".join([Path(sys.executable).name] + sys.argv),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "jax": jax.__version__,
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "device": str(jax.devices()[0]),
        "note": "per-step times are medians over repeats of fori_loop calls of `inner` steps",
    }
    from vtts_jax.io import write_json

    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, {"meta": meta, "results": results})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
