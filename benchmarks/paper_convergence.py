"""The paper's convergence study (Liang et al. 2026, Section 2.3, Figs. 4-5), reduced scale.

A 6-car type-B train at 60 km/h on AAR class 6 track (``vtts_jax.track``) gives the fastener
forces; they load the H = 13 m tunnel in Table 3's layers
(``vtts_jax.soil.sources.train_loads``, both rails, half model); the vertical acceleration at
point A (ground surface above the tunnel centre line at mid-length) is recorded for

* element sizes 1.5 / 1.0 / 0.5 m at the auto (stable) dt (the paper's Fig. 4), and
* dt = auto, auto/2, auto/4 at 1.0 m (its Fig. 5),

and compared with the finest case of each study: relative L2 differences over the whole record
(unfiltered, and after zero-phase Butterworth lowpasses, stated), peaks, timings. Everything is
float32 (the solver's default). Writes ``benchmarks/results/paper_convergence.json``, the
histories to ``benchmarks/results/paper_convergence_histories.npz`` and the figures
``docs/paper_convergence_mesh.png``, ``docs/paper_convergence_dt.png``,
``docs/paper_convergence_spectra.png``.

    python benchmarks/paper_convergence.py [--config configs/paper/convergence.toml]
        [--cases h1.5,h1.0,h0.5,dt0.5,dt0.25] [--duration S] [--out benchmarks/results]
        [--figures docs] [--plot-only]

The results file is rewritten after every case, so a long run keeps what it finished.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.config import load_toml  # noqa: E402
from vtts_jax.io import save_figure, write_json, write_npz  # noqa: E402

LOWPASS_HZ = (40.0, 160.0)  # [Hz] filtered comparisons: 4th-order Butterworth, zero-phase
COMMON_FS = 10000.0  # [Hz] common time grid of the stored / compared histories
#: one-third-octave bands 10 Hz .. 1.6 kHz (base-2 centres, IEC 61260 style)
BAND_CENTRES = 1000.0 * 2.0 ** (np.arange(-20, 3) / 3.0)
BAND_EDGES = np.concatenate([BAND_CENTRES / 2 ** (1 / 6), BAND_CENTRES[-1:] * 2 ** (1 / 6)])


def track_forces(cfg: dict) -> dict:
    """Run the track model of the config's [train] tables; forces + the wheel layout."""
    import jax

    from vtts_jax.track import config as tc
    from vtts_jax.track import runners
    from vtts_jax.track import simulate as sm
    from vtts_jax.track.factory import build_model

    tcfg = tc.resolve(copy.deepcopy(cfg.get("train", {})))
    model = build_model(tcfg)
    speed, cls, seed = tc.scenario(tcfg)
    t0 = time.perf_counter()
    with jax.enable_x64(tcfg["simulation"]["precision"] == "float64"):
        out = runners.simulate_jit(model, speed, cls, jax.random.PRNGKey(seed))
        out = {k: np.asarray(v) for k, v in out.items()}
    geo = sm.geometry(model)
    return {
        "t": out["t"].astype(float),
        "fastener_force": out["fastener_force"].astype(float),
        "support_x": out["support_x"].astype(float),
        "wheel_force": out["wheel_force"].astype(float),
        "wheel_x0": np.asarray(geo.wheel_x0, float),
        "speed": float(speed),
        "track_class": cls,
        "seed": seed,
        "static_wheel_load": float(out["static_wheel_load"]),
        "wall_s": time.perf_counter() - t0,
        "n_cars": int(tcfg["train"]["n_cars"]),
    }


def geometry_cfg(cfg: dict, h: float, fmax: float) -> dict:
    from vtts_jax.soil.mesh.config import GEOMETRY_TABLES

    g = {k: copy.deepcopy(cfg[k]) for k in GEOMETRY_TABLES + ("absorbing",) if k in cfg}
    g["mesh"]["element_size"] = h
    g["mesh"]["fmax_hz"] = fmax
    return g


def run_case(cfg: dict, forces: dict, h: float, fmax: float, dt_factor: float,
             duration: float, x_offset: float, t_track0: float, float64: bool = False) -> dict:
    """One soil run; returns the record at A and the run's figures."""
    import jax

    with jax.enable_x64(float64):
        return _run_case(cfg, forces, h, fmax, dt_factor, duration, x_offset, t_track0, float64)


def _run_case(cfg, forces, h, fmax, dt_factor, duration, x_offset, t_track0, float64):
    import jax.numpy as jnp

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run, solver_options
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.train_loads import fastener_loads

    study = cfg["study"]
    run = parse_run({k: cfg[k] for k in ("absorbing", "time", "solver") if k in cfg})
    t_setup = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the size-rule warnings of the two top layers
        spec = parse_geometry(geometry_cfg(cfg, h, fmax))
    mesh, materials, report = build_mesh(spec)
    tl = cfg.get("train_loads", {})
    loads = fastener_loads(
        mesh, forces["t"], forces["fastener_force"], forces["support_x"],
        x_offset=x_offset, t_start=t_track0, duration=duration,
        rail_half_gauge=tl.get("rail_half_gauge", 0.7175), x_margin=tl.get("x_margin", 0.0),
    )
    # the paper's study varies the one global step: single rate (LTS would set the coarse one)
    kw = {**solver_options(run), "time_stepping": "single"}
    kw.pop("dt")
    kw.update(loads=[loads.load], receivers=np.array([study["point_a"]], float),
              receiver_keys=["study.point_a"], receiver_names=["A"],
              dtype=jnp.float64 if float64 else jnp.float32)
    solver = SoilSolver(mesh, materials, dt="auto", **kw)
    dt_auto = solver.dt
    if dt_factor != 1.0:
        solver = SoilSolver(mesh, materials, dt=dt_factor * dt_auto, **kw)
    setup = time.perf_counter() - t_setup
    n_steps = solver.n_steps_for(duration)
    load0 = os.getloadavg()[0]
    res = solver.run(n_steps, progress=True)
    load1 = os.getloadavg()[0]
    f_total = loads.total_vertical_force(res.t[:: max(1, n_steps // 2000)])
    return {
        "element_size": h,
        "fmax_hz": fmax,
        "dt_factor": dt_factor,
        "dtype": "float64" if float64 else "float32",
        "dt": solver.dt,
        "dt_auto": dt_auto,
        "dt_stable": solver.dt_stable,
        "n_steps": n_steps,
        "n_elements": mesh.n_elements,
        "n_nodes": mesh.n_nodes,
        "unknowns": 3 * mesh.n_nodes,
        "n_supports_loaded": int(loads.support_index.size),
        "loads_info": loads.info(),
        "setup_s": setup,
        "compile_s": res.compile_time,
        "wall_s": res.wall_time,
        "s_per_step": res.wall_time / n_steps,
        "million_element_updates_per_s": mesh.n_elements * n_steps / res.wall_time / 1e6,
        "loadavg_1min_start_end": [load0, load1],
        "max_abs_total_force_N": float(np.max(np.abs(f_total))),
        "total_force_at_t0_N": float(loads.total_vertical_force(np.zeros(1))[0]),
        "t": res.t,
        "a_z": res.acceleration[0, :, 2].astype(float),
        "v_z": res.velocity[0, :, 2].astype(float),
        "u_z": res.displacement[0, :, 2].astype(float),
    }


def on_grid(t: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    return np.interp(grid, t, y)


def lowpass(y: np.ndarray, fs: float, fc: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(4, fc, btype="low", fs=fs, output="sos")
    return sosfiltfilt(sos, y)


def compare(cases: dict, names: list[str], ref: str) -> dict:
    """Relative L2 differences to ``ref`` and peaks, unfiltered and lowpassed."""
    out = {}
    r = cases[ref]["a_grid"]
    for n in names:
        a = cases[n]["a_grid"]
        d = {
            "peak_abs_a_z": float(np.max(np.abs(a))),
            "reference": ref,
            "rel_l2": float(np.linalg.norm(a - r) / np.linalg.norm(r)),
        }
        for fc in LOWPASS_HZ:
            af, rf = lowpass(a, COMMON_FS, fc), lowpass(r, COMMON_FS, fc)
            d[f"peak_abs_a_z_lowpass_{fc:g}Hz"] = float(np.max(np.abs(af)))
            d[f"rel_l2_lowpass_{fc:g}Hz"] = float(
                np.linalg.norm(af - rf) / np.linalg.norm(rf)
            )
        # one-third-octave bands: level difference to the reference [dB]
        db = 20.0 * np.log10(band_rms(a, COMMON_FS, BAND_EDGES) / band_rms(r, COMMON_FS,
                                                                            BAND_EDGES))
        d["band_centres_hz"] = [round(float(c), 2) for c in BAND_CENTRES]
        d["band_level_diff_db"] = [round(float(x), 3) for x in db]
        for tol in (1.0, 3.0):
            bad = np.flatnonzero(np.abs(db) > tol)
            d[f"bands_within_{tol:g}dB_up_to_hz"] = (
                float(BAND_CENTRES[bad[0] - 1]) if bad.size and bad[0] > 0
                else (None if bad.size else float(BAND_CENTRES[-1]))
            )
        out[n] = d
    return out


def studies(cases: dict, mesh_names: list, dt_names: list, f64_names: list) -> dict:
    """The comparisons: mesh (ref. finest), dt (ref. smallest), float32 vs float64."""
    out = {}
    for key, names in (("mesh_study", mesh_names), ("dt_study", dt_names),
                       ("dt_study_float64", f64_names)):
        present = [n for n in names if n in cases]
        out[key] = compare(cases, present, present[-1]) if present else {}
    out["precision_study"] = {
        n: compare(cases, [n[:-4]], n)[n[:-4]]
        for n in f64_names if n in cases and n[:-4] in cases
    }
    return out


def band_rms(a: np.ndarray, fs: float, edges: np.ndarray) -> np.ndarray:
    """|FFT| summed in bands, after a Tukey(0.2) window (the records do not end at zero: without
    it the end jump leaks a 1/f floor into the high bands)."""
    from scipy.signal.windows import tukey

    spec = np.fft.rfft(a * tukey(a.size, 0.2))
    f = np.fft.rfftfreq(a.size, 1.0 / fs)
    p = np.abs(spec) ** 2
    return np.array([np.sqrt(p[(f >= lo) & (f < hi)].sum()) for lo, hi in zip(edges[:-1],
                                                                               edges[1:],
                                                                               strict=True)])


def figures(cases: dict, mesh_names, dt_names, fig_dir: Path, forces_info: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = ["-", "--", ":", "-.", (0, (5, 1))]
    for names, label, fname, lab in (
        (mesh_names, "element size", "paper_convergence_mesh.png",
         lambda c: f"h = {c['element_size']:g} m (fmax {c['fmax_hz']:g} Hz), float32"),
        (dt_names, "time step", "paper_convergence_dt.png",
         lambda c: f"dt = {c['dt'] * 1e6:.2f} us (auto x {c['dt_factor']:g}), h = "
                   f"{c['element_size']:g} m, {c.get('dtype') or 'float32'}"),
    ):
        present = [n for n in names if n in cases]
        if not present:
            continue
        fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        for i, n in enumerate(present):
            c = cases[n]
            ls = styles[i % len(styles)]
            axes[0].plot(c["t_grid"], c["a_grid"], linestyle=ls, lw=0.8, label=lab(c))
            axes[1].plot(c["t_grid"], lowpass(c["a_grid"], COMMON_FS, 40.0), linestyle=ls,
                         lw=1.0, label=lab(c))
        axes[0].set_ylabel("a_z at A [m/s²] (unfiltered)")
        axes[1].set_ylabel("a_z at A [m/s²], lowpass 40 Hz")
        axes[1].set_xlabel("soil time t [s]")
        axes[0].set_title(
            f"Point A, {label} study: 60 km/h, AAR class 6 (seed {forces_info['seed']}), "
            "H = 13 m, reduced half model (dtype as labelled)", fontsize=9)
        axes[0].legend(fontsize=8)
        axes[1].text(0.01, 0.02, "4th-order Butterworth, zero-phase (sosfiltfilt)",
                     transform=axes[1].transAxes, fontsize=7)
        for ax in axes:
            ax.grid(alpha=0.3)
        save_figure(fig, fig_dir / fname)
        plt.close(fig)

    # one-third-octave band spectra of the unfiltered records
    centres, edges = BAND_CENTRES, BAND_EDGES
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, n in enumerate([n for n in dict.fromkeys(mesh_names + dt_names) if n in cases]):
        c = cases[n]
        ax.loglog(centres, band_rms(c["a_grid"], COMMON_FS, edges), marker="o",
                  linestyle=styles[i % len(styles)], ms=3, lw=0.8, label=n)
    ax.set_xlabel("1/3-octave band centre [Hz]")
    ax.set_ylabel("band amplitude of a_z at A (rel.; Tukey 0.2 window)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax.set_title("Point A: band spectra of the whole records", fontsize=9)
    save_figure(fig, fig_dir / "paper_convergence_spectra.png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs/paper/convergence.toml"))
    ap.add_argument("--cases", default="")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results"))
    ap.add_argument("--figures", default=str(ROOT / "docs"))
    ap.add_argument("--plot-only", action="store_true", help="figures from the stored npz")
    args = ap.parse_args(argv)
    cfg = load_toml(args.config)
    study = cfg["study"]
    duration = args.duration or float(cfg["time"]["duration"])
    out = Path(args.out)
    sizes = [float(h) for h in study["element_sizes"]]
    h_dt = float(study["dt_study_size"])
    factors = [float(f) for f in study["dt_factors"]]
    mesh_names = [f"h{h:g}" for h in sizes]
    dt_names = [f"h{h_dt:g}" if f == 1.0 else f"dt{f:g}" for f in factors]
    f64_names = [dt_names[0] + "_f64", dt_names[-1] + "_f64"]
    order = (mesh_names[:2] + [n for n in dt_names if n not in mesh_names] + mesh_names[2:]
             + f64_names)
    want = [c for c in args.cases.split(",") if c] or order
    npz_path = out / "paper_convergence_histories.npz"
    grid = np.arange(int(np.floor(duration * COMMON_FS)) + 1) / COMMON_FS

    if args.plot_only:
        z = np.load(npz_path)
        cases = {n: {"t_grid": z["t"], "a_grid": z[n]} for n in z.files if n != "t"}
        import json

        meta = json.loads((out / "paper_convergence.json").read_text())["cases"]
        for n in cases:
            cases[n].update({k: meta[n].get(k) for k in ("element_size", "fmax_hz", "dt",
                                                         "dt_factor", "dtype")})
        full = json.loads((out / "paper_convergence.json").read_text())
        full.update(studies(cases, mesh_names, dt_names, f64_names))
        write_json(out / "paper_convergence.json", full)
        figures(cases, mesh_names, dt_names + f64_names, Path(args.figures),
                {"seed": cfg["train"]["scenario"]["seed"]})
        return 0

    forces = track_forces(cfg)
    t_track0 = float(study["t_track0"])
    # leading axle at soil x = front_axle_x0 at soil t = 0
    x_offset = float(study["front_axle_x0"]) - (forces["wheel_x0"].max()
                                                + forces["speed"] * t_track0)
    print(f"track model: {forces['wall_s']:.1f} s; x_offset = {x_offset:.3f} m; "
          f"loadavg {os.getloadavg()}", flush=True)
    result = {
        "description": "Paper Figs. 4-5 convergence study at reduced scale (see docs/"
                       "verification_paper_convergence.md)",
        "config": str(Path(args.config).resolve().relative_to(ROOT))
        if Path(args.config).resolve().is_relative_to(ROOT) else args.config,
        "duration_s": duration,
        "dtype": "float32 (cases named *_f64: float64, to measure float32 round-off)",
        "point_a": study["point_a"],
        "x_offset_m": x_offset,
        "t_track0_s": t_track0,
        "track": {k: forces[k] for k in ("speed", "track_class", "seed", "static_wheel_load",
                                          "wall_s", "n_cars")},
        "cpu_count": os.cpu_count(),
        "cases": {},
    }
    cases: dict[str, dict] = {}
    stored: dict[str, np.ndarray] = {"t": grid}
    if npz_path.exists() and args.cases:
        # keep the cases a previous run finished
        prev = np.load(npz_path)
        if prev["t"].shape == grid.shape:
            stored.update({n: prev[n] for n in prev.files if n != "t"})
        import json

        old = json.loads((out / "paper_convergence.json").read_text())
        result["cases"].update({n: old["cases"][n] for n in old.get("cases", {}) if n in stored})
        for n in result["cases"]:
            cases[n] = dict(result["cases"][n], t_grid=grid, a_grid=stored[n])
    for name in order:
        if name not in want:
            continue
        base, f64 = (name[:-4], True) if name.endswith("_f64") else (name, False)
        if base.startswith("h"):
            h, f = float(base[1:]), 1.0
        else:
            h, f = h_dt, float(base[2:])
        fmax = float(cfg["mesh"]["fmax_hz"]) if h <= 1.0 + 1e-9 else float(study["fmax_hz_coarse"])
        print(f"case {name}: h = {h} m, fmax = {fmax} Hz, dt factor {f}", flush=True)
        c = run_case(cfg, forces, h, fmax, f, duration, x_offset, t_track0, f64)
        c["t_grid"], c["a_grid"] = grid, on_grid(c["t"], c["a_z"], grid)
        cases[name] = c
        stored[name] = c["a_grid"]
        result["cases"][name] = {k: v for k, v in c.items()
                                 if k not in ("t", "a_z", "v_z", "u_z", "t_grid", "a_grid")}
        result["cases"][name]["peak_abs_a_z_raw"] = float(np.max(np.abs(c["a_z"])))
        result["cases"][name]["peak_abs_v_z"] = float(np.max(np.abs(c["v_z"])))
        result["cases"][name]["peak_abs_u_z"] = float(np.max(np.abs(c["u_z"])))
        print(f"  {name}: {c['n_steps']} steps, dt {c['dt']:.4g} s, wall {c['wall_s']:.1f} s "
              f"({c['million_element_updates_per_s']:.2f} M el/s), peak |a_z| "
              f"{result['cases'][name]['peak_abs_a_z_raw']:.4g} m/s^2", flush=True)
        result.update(studies(cases, mesh_names, dt_names, f64_names))
        write_json(out / "paper_convergence.json", result)
        write_npz(npz_path, **stored)
    figures(cases, mesh_names, dt_names + f64_names, Path(args.figures),
            {"seed": forces["seed"]})
    print(f"wrote {out / 'paper_convergence.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
