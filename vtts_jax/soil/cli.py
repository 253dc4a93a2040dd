"""``vtts mesh`` and ``vtts soil``: run a soil config from the command line.

``run_soil(config, out_dir)`` validates the whole config (geometry tables through
:mod:`~vtts_jax.soil.mesh.config`, run tables through :mod:`~vtts_jax.soil.run_config`),
meshes, runs the explicit solver in chunks (progress on stderr, receivers streamed to disk) and
writes into ``out_dir``:

* ``receivers.npz``: ``t`` (n_t,) [s], ``coords`` (n_rec, 3) [m], ``names``, ``displacement``,
  ``velocity``, ``acceleration`` (n_rec, n_t, 3) [m, m/s, m/s^2], ``load`` (n_t,) [N] (the first
  load's force; loads are ordered point, moving, train -- for a train the sum of its forces),
  ``load_xyz`` (3,) [m] (its point of application; at t = 0 for a moving load),
  ``loads`` (n_loads, n_t), ``loads_xyz`` (n_loads, n_t, 3), ``dt``, ``steps_done``,
  ``n_steps``, ``complete``;
* ``summary.json``: peaks per receiver, dt, stable dt, steps, wall and compile time, speed,
  mesh counts;
* ``config.resolved.json``: every parameter used (SI; each material with density,
  youngs_modulus, poisson_ratio, damping_ratio) plus derived values (dt, Rayleigh coefficients);
* ``receivers.png``: the receiver histories; ``surface_snapshots.npz`` if ``[output]
  snapshots = true``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError, check_keys, load_toml
from vtts_jax.io import (
    check_output_dir,
    check_output_file,
    run_folder,
    save_figure,
    write_json,
)
from vtts_jax.progress import check_interrupt

#: Largest mesh accepted (elements; the paper's full half model has about 3.5e5).
MAX_ELEMENTS = 20_000_000
#: Longest run accepted (time steps).
MAX_STEPS = 10_000_000


def memory_limit_bytes() -> int:
    """Largest run accepted: half of this machine's physical memory (8 GiB if unknown)."""
    import os

    try:
        return int(0.5 * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def _check_mesh_size(spec) -> None:
    """Refuse, before meshing, a model whose element count is absurd (with the figure)."""
    d, h = spec.domain, spec.mesh["element_size"]
    width = d["width_y"] / (2.0 if d["half_model"] else 1.0)
    # an order-N element holds N^3 times the nodes: count it as N^3 hex8-sized cells
    order = spec.mesh["order"]
    n_el = (d["length_x"] / h) * (width / h) * (d["depth"] / h) * order**3
    if n_el > MAX_ELEMENTS:
        per = f" (each order-{order} element counted as {order**3})" if order > 1 else ""
        raise ConfigError(
            f"config key 'mesh.element_size' = {h!r} makes about {n_el:.3g} elements on the "
            f"{d['length_x']:g} x {d['width_y']:g} x {d['depth']:g} m domain{per}: allowed at "
            f"most {MAX_ELEMENTS:.0e} (coarsen mesh.element_size or shrink the domain)"
        )


def _check_run_size(solver, n_steps: int, n_rec: int, run: dict[str, Any]) -> None:
    """Refuse, before compiling, a run whose step count or recorded data would be absurd."""
    t = run["time"]
    if n_steps > MAX_STEPS:
        raise ConfigError(
            f"config key 'time.duration' = {t.duration!r} needs {n_steps:.3g} steps of "
            f"dt = {solver.dt:.3g} s: allowed at most {MAX_STEPS:.0e} (shorten the run)"
        )
    item = 8 if t.dtype == "float64" else 4
    rec = 2 * n_rec * n_steps * 9 * item  # u, v, a of every receiver, kept and concatenated
    snaps = 0
    out = run["output"]
    if out.snapshots:
        n_surf = np.size(solver.mesh.node_sets.get("surface", [])) * solver.mesh.n_x_nodes
        snaps = 2 * n_surf * 3 * item * (n_steps // out.snapshot_interval + 1)
    limit = memory_limit_bytes()
    if rec + snaps > limit:
        raise ConfigError(
            f"the run would record about {(rec + snaps) / 1e9:.3g} GB ({n_rec} receivers"
            f"{', surface snapshots' if snaps else ''} over {n_steps} steps; time.duration = "
            f"{t.duration!r}): limit {limit / 1e9:.3g} GB, half of this machine's memory "
            "(shorten the run, use fewer receivers or a larger output.snapshot_interval)"
        )


def _load(config_path: str | Path) -> tuple[dict[str, Any], Any, dict[str, Any]]:
    from vtts_jax.soil.mesh.config import GEOMETRY_TABLES, parse_geometry
    from vtts_jax.soil.run_config import RUN_TABLES, parse_run

    cfg = load_toml(config_path)
    check_keys(cfg, GEOMETRY_TABLES + RUN_TABLES)
    spec = parse_geometry(cfg, base_dir=Path(config_path).parent)
    run = parse_run(cfg)
    return cfg, spec, run


def run_mesh(config_path: str | Path, out_file: str | Path) -> Path:
    """Mesh a config's geometry and write it (VTU or XDMF by suffix) with material ids."""
    from vtts_jax.soil.mesh.io import SUFFIXES, write_mesh  # JAX-free

    out_file = check_output_file(out_file, suffixes=SUFFIXES)
    _, spec, _ = _load(config_path)
    _check_mesh_size(spec)
    from vtts_jax.soil.mesh.build import build_mesh
    mesh, _, report = build_mesh(spec)
    check_interrupt()
    if spec.mesh["order"] == 1:
        path = write_mesh(mesh, out_file, node_sets=True)
    else:
        # the GLL nodes with the tunnel's circles curved (VTK Lagrange hexahedra in .vtu)
        from vtts_jax.soil.factory import element_mesh
        from vtts_jax.soil.mesh.sem_io import write_sem_mesh

        path = write_sem_mesh(element_mesh(mesh, spec), out_file, mesh.material_names)
    print(report.summary())
    print(f"wrote {path}")
    return path


def run_soil(config_path: str | Path, out_dir: str | Path, progress: bool = True) -> Path:
    """Run a soil config's loads and receivers; see the module docstring for the files.

    The files (receivers streamed during the run) are staged and replace ``out_dir`` as a whole
    at the end (:func:`vtts_jax.io.run_folder`); an interrupted or failed run leaves ``out_dir``
    as it was and its own files in ``<out_dir>.partial``."""
    out_dir = check_output_dir(out_dir)
    # the whole config is checked before JAX is imported (an error comes back in well under 1 s)
    cfg, spec, run = _load(config_path)
    if not run["loads"]["point"] and not run["loads"]["moving"] and run["train_loads"] is None:
        raise ConfigError(
            "config has no loads: add [[loads.point]], [[loads.moving]] or [train_loads]"
        )
    if not run["receivers"]:
        raise ConfigError("config has no receivers: add [[receivers]] or a [receivers] line")
    _check_mesh_size(spec)
    import jax

    from vtts_jax.soil.factory import element_mesh, solver_from_run
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import resolved_geometry
    from vtts_jax.soil.run_config import build_loads, resolved_run

    float64 = run["time"].dtype == "float64"
    with jax.enable_x64(float64), run_folder(out_dir) as out:
        t_setup = time.perf_counter()
        mesh, materials, report = build_mesh(spec)
        mesh = element_mesh(mesh, spec)
        loads = build_loads(mesh, run)
        train_info = None
        if run["train_loads"] is not None:
            from vtts_jax.soil.sources.train_loads import train_loads_from_config

            train = train_loads_from_config(
                mesh, cfg["train_loads"], duration=run["time"].duration,
                base_dir=Path(config_path).parent,
            )
            loads.append(train.load)
            train_info = train.info()
        solver = solver_from_run(
            mesh, materials, run, loads=loads,
            snapshot_every=run["output"].snapshot_interval if run["output"].snapshots else 0,
        )
        names = solver.receiver_names
        setup_time = time.perf_counter() - t_setup
        n_steps = solver.n_steps_for(run["time"].duration)
        _check_run_size(solver, n_steps, len(names), run)
        check_interrupt()
        resolved = resolved_geometry(spec)
        resolved.update(resolved_run(run))
        resolved["derived"] = solver.info.derived(n_steps)
        if train_info is not None:
            resolved["derived"]["train_loads"] = train_info
        write_json(out / "config.resolved.json", resolved)
        res = solver.run(n_steps, out_dir=out, progress=progress)
        summ = _summary(res, names, report, setup_time, mesh)
        write_json(out / "summary.json", summ)
        if run["output"].figure:
            _figure(res, names, out / "receivers.png")
    if progress:
        peak = max((p["peak_velocity_norm"] for p in summ["receivers"]), default=0.0)
        print(f"vtts soil: wrote {out_dir} ({res.steps_done} steps of {res.dt:.3g} s, "
              f"{res.wall_time:.1f} s); peak receiver velocity {peak:.3g} m/s")
    return out_dir


def _summary(res, names, report, setup_time, mesh) -> dict[str, Any]:
    peaks = []
    for i, name in enumerate(names):
        u, v, a = res.displacement[i], res.velocity[i], res.acceleration[i]
        peaks.append({
            "name": name,
            "coords": res.coords[i],
            "peak_displacement": np.abs(u).max(axis=0),  # per component [m]
            "peak_velocity": np.abs(v).max(axis=0),  # [m/s]
            "peak_acceleration": np.abs(a).max(axis=0),  # [m/s^2]
            "peak_displacement_norm": float(np.linalg.norm(u, axis=1).max(initial=0.0)),
            "peak_velocity_norm": float(np.linalg.norm(v, axis=1).max(initial=0.0)),
            "peak_acceleration_norm": float(np.linalg.norm(a, axis=1).max(initial=0.0)),
        })
    per_step = res.wall_time / max(res.steps_done, 1)
    return {
        "receivers": peaks,
        "dt": res.dt,
        "dt_stable": res.dt_stable,
        "dt_stable_undamped": res.dt_undamped,
        "n_steps": res.n_steps,
        "steps_done": res.steps_done,
        "complete": res.complete,
        "duration": res.steps_done * res.dt,
        "setup_time_s": setup_time,
        "compile_time_s": res.compile_time,
        "wall_time_s": res.wall_time,
        "wall_time_per_step_s": per_step,
        "million_element_updates_per_s": mesh.n_elements / per_step / 1e6 if per_step else 0,
        "mesh": {
            "n_nodes": report.n_nodes,
            "n_elements": report.n_elements,
            "n_dofs": report.n_dofs,
            "n_section_nodes": report.n_section_nodes,
            "n_section_quads": report.n_section_quads,
            "n_x_nodes": report.n_x_nodes,
            "dx": report.dx,
        },
        "mesh_warnings": report.warnings,
    }


def _figure(res, names, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    fields = (
        (res.displacement, "u_z [m]"),
        (res.velocity, "v_z [m/s]"),
        (res.acceleration, "a_z [m/s$^2$]"),
    )
    shown = list(range(min(len(names), 8)))
    for ax, (f, label) in zip(axes, fields, strict=True):
        for i in shown:
            ax.plot(res.t, f[i, :, 2], lw=0.8, label=names[i])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("receiver histories (vertical)")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
