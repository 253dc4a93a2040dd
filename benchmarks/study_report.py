"""The paper study's sweep and report (called by benchmarks/paper_study.py): every depth's
scenarios by superposition (the track forces computed once, reused for every depth), the
figures and CSVs under docs/paper_study<tag>/, and docs/paper_study<tag>.md with the timings and
the paper's claims side by side with what the model gives."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEEDS = [60.0, 80.0, 100.0]
CLASSES = [1, 2, 3, 4, 5, 6]
#: seeds per (speed, class): the irregularity is random; 2 give a mean and a spread (reported
#: next to the trends) at 36 track-model scenarios in all, shared by every depth
SEEDS = 2


def _sweep_depth(depth: int, variant):
    """Every scenario at one depth, one speed at a time: each speed gets its own passage (the
    track model runs that speed's whole passage on a rail sized for it, about half the cost of
    one layout for all speeds), its forces computed once and reused for every depth."""
    from paper_study import paper_config

    from vtts_jax.response.config import parse_run_config
    from vtts_jax.response.run import Stages
    from vtts_jax.response.sweep import run_sweep

    parts = []
    for v in SPEEDS:
        cfg = paper_config(depth, variant)
        cfg["sweep"] = {"speed_kmh": [v], "track_class": CLASSES, "seeds": SEEDS, "batch": 6}
        rc = parse_run_config(cfg, ROOT / "configs" / "paper")
        forces, layout = _forces_cache(v)
        # maps (Fig. 9) at the paper's H = 13 m only; the layout keeps room for them at every
        # depth so that every depth sees the same passage (and the same track forces)
        res = run_sweep(rc, Stages(3), forces=forces, keep_forces=forces is None,
                        with_map=depth == 13, layout=layout)
        if forces is None:
            _forces_cache(v, res.forces, res.prep.layout)
        parts.append(res)
    return _merge(parts)


def _merge(parts):
    """One SweepResult of several (scenario axis 0 concatenated)."""
    import dataclasses

    first = parts[0]
    cat = lambda get: np.concatenate([get(p) for p in parts])  # noqa: E731
    spectra = {k: (v if np.ndim(v) == 1 else cat(lambda p, k=k: p.spectra[k]))
               for k, v in first.spectra.items()}
    times = {k: sum(p.times.get(k, 0.0) for p in parts) for k in first.times}
    return dataclasses.replace(
        first, speed_kmh=cat(lambda p: p.speed_kmh), track_class=cat(lambda p: p.track_class),
        seed=cat(lambda p: p.seed),
        metrics={k: cat(lambda p, k=k: p.metrics[k]) for k in first.metrics},
        spectra=spectra, wheel={k: cat(lambda p, k=k: p.wheel[k]) for k in first.wheel},
        map=None if first.map is None else {k: cat(lambda p, k=k: p.map[k]) for k in first.map},
        times=times, forces=[],
    )


def _means(res, key, receivers=slice(None)):
    from vtts_jax.response.sweep import mean_over_seeds

    return mean_over_seeds(res, res.metrics[key][:, receivers])


def _spread(res, key, i):
    """max over (speed, class) of the seeds' (max - min) / mean of column key at receiver i."""
    out = 0.0
    for v in np.unique(res.speed_kmh):
        for c in np.unique(res.track_class):
            x = res.metrics[key][(res.speed_kmh == v) & (res.track_class == c), i]
            out = max(out, float((x.max() - x.min()) / x.mean()))
    return out


def trend_counts(peak: dict) -> tuple[int, int, int, int]:
    """The paper's two trends in ``{(speed, class): value}``: (classes whose value rises with
    every speed step, classes, speeds whose value falls with every class step, speeds)."""
    speeds = sorted({v for v, _ in peak})
    classes = sorted({c for _, c in peak})
    rising = lambda vals: all(b > a for a, b in zip(vals, vals[1:], strict=False))  # noqa: E731
    up = sum(rising([peak[(v, c)] for v in speeds]) for c in classes)
    down = sum(rising([peak[(v, c)] for c in reversed(classes)]) for v in speeds)
    return up, len(classes), down, len(speeds)


def _forces_cache(speed, res=None, layout=None):
    """The trimmed track forces of every batch and their passage layout, kept on disk so that
    separate runs of the study (one depth now, the others later) share one track-model run.
    Returns (forces list, layout) or (None, None). The depths' meshes differ in x spacing
    (0.8-1 m: the element-size rule of the tunnel's layer) and so in reach by < 1 m; every depth
    uses the first one's layout, whose start and end margins (the 1 s settle time at speed,
    17-28 m) cover that."""
    import dataclasses
    import os

    from vtts_jax.response.passage import PassageLayout, TrackForces

    cache = Path(os.environ.get("VTTS_CACHE_DIR") or Path("~/.cache/vtts").expanduser())
    path = cache / f"paper_study_forces_{speed:g}kmh_s{SEEDS}.npz"
    if res is None:
        if not path.is_file():
            return None, None
        with np.load(path) as z:
            n = int(z["n_batches"])
            lay = json.loads(str(z["layout"]))
            lay["map_x"] = np.asarray(lay["map_x"])
            return [TrackForces(t=z["t"], fastener_force=z[f"ff{i}"], support_x=z["support_x"],
                                wheel_force=z[f"wf{i}"], speed_kmh=z[f"v{i}"],
                                track_class=z[f"c{i}"], seed=z[f"s{i}"],
                                static_wheel_load=float(z["p0"])) for i in range(n)], \
                PassageLayout(**lay)
    from vtts_jax.io import write_npz

    lay = dataclasses.asdict(layout)
    lay["map_x"] = np.asarray(lay["map_x"]).tolist()
    arrays = {"n_batches": len(res), "t": res[0].t, "support_x": res[0].support_x,
              "p0": res[0].static_wheel_load, "layout": json.dumps(lay)}
    for i, f in enumerate(res):
        arrays.update({f"ff{i}": f.fastener_force, f"wf{i}": f.wheel_force[:, :4],
                       f"v{i}": f.speed_kmh, f"c{i}": f.track_class, f"s{i}": f.seed})
    write_npz(path, **arrays)
    return res, layout


def _result_path(depth: int, tag: str = "") -> Path:
    import os

    cache = Path(os.environ.get("VTTS_CACHE_DIR") or Path("~/.cache/vtts").expanduser())
    return cache / (f"paper_study_h{depth}{tag}_s{SEEDS}_"
                    f"{'_'.join(f'{v:g}' for v in SPEEDS)}.npz")


def _save_result(depth: int, res, tag: str = "") -> None:
    """A depth's metrics, kept so that a later run of the study (other depths) reuses them."""
    from vtts_jax.io import write_npz

    g = res.prep.greens
    arrays = {"speed_kmh": res.speed_kmh, "track_class": res.track_class, "seed": res.seed,
              "times": json.dumps(res.times, default=float),
              "greens_info": json.dumps({k: g.info.get(k) for k in (
                  "wall_s", "record_length_s", "energy_ratio_at_end", "stopped_by", "damping",
                  "beta_applied_fraction_of_elements")}, default=float),
              "receiver_y": g.receiver_y, "receiver_z": g.receiver_z,
              "names": np.array(res.prep.soil.receiver_names), "n_line": res.prep.soil.n_line,
              "depth": res.prep.soil.tunnel_depth, "n_elements": res.prep.soil.mesh.n_elements,
              "map_x": res.prep.layout.map_x, "greens_reused": res.prep.greens_reused,
              "greens_key": str(g.key)}
    for group, d in (("m", res.metrics), ("s", res.spectra), ("w", res.wheel),
                     ("p", res.map or {})):
        for k, v in d.items():
            arrays[f"{group}:{k}"] = v
    write_npz(_result_path(depth, tag), **arrays)


def _load_result(depth: int, tag: str = "", greens_key: str | None = None):
    """A saved depth as a light stand-in for a SweepResult (what the report reads), or None
    (none saved, or, with ``greens_key``, saved from other Green's functions than those of that
    key: a fix of the solver bumps the Green's schema and so the key)."""
    from types import SimpleNamespace

    path = _result_path(depth, tag)
    if not path.is_file():
        return None
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    saved = str(d["greens_key"]) if "greens_key" in d else None
    if greens_key is not None and saved != greens_key:
        print(f"H = {depth} m: the metrics in {path} are from other Green's functions "
              f"(key {str(saved)[:12]}, now {greens_key[:12]}): recomputed", flush=True)
        return None
    grp = lambda g: {k.split(":", 1)[1]: v for k, v in d.items() if k.startswith(g + ":")}  # noqa: E731
    gi = json.loads(str(d["greens_info"]))
    greens = SimpleNamespace(receiver_y=d["receiver_y"], receiver_z=d["receiver_z"], info=gi)
    soil = SimpleNamespace(n_line=int(d["n_line"]), tunnel_depth=float(d["depth"]),
                           receiver_names=list(d["names"]),
                           mesh=SimpleNamespace(n_elements=int(d["n_elements"])))
    prep = SimpleNamespace(greens=greens, soil=soil, layout=SimpleNamespace(map_x=d["map_x"]),
                           greens_reused=bool(d["greens_reused"]))
    return SimpleNamespace(speed_kmh=d["speed_kmh"], track_class=d["track_class"],
                           seed=d["seed"], metrics=grp("m"), spectra=grp("s"),
                           wheel=grp("w"), map=grp("p") or None, prep=prep,
                           times=json.loads(str(d["times"])))


def run_study(depths, variant, greens_keys: dict | None = None,
              load_note: str | None = None) -> int:
    """Every depth's sweep (cached metrics reused where they are from the Green's functions of
    ``greens_keys[depth]``, or always without it), the figures, CSVs, timings.json and the
    markdown report of ``variant`` (paper_study.Variant): docs/paper_study<tag>[.md].
    ``load_note``: what else ran on the machine beside the runs, for the timings' line."""
    from vtts_jax.report import figures
    from vtts_jax.response.sweep import write_sweep
    from vtts_jax.response.zones import amplification_zones

    tag = variant.tag
    out = ROOT / "docs" / f"paper_study{tag}"
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    t_all = time.perf_counter()
    for h in depths:
        res = _load_result(h, tag, None if greens_keys is None else greens_keys.get(h))
        if res is not None:
            print(f"H = {h} m: metrics reused from {_result_path(h, tag)}", flush=True)
            results[h] = res
            continue
        t0 = time.perf_counter()
        res = _sweep_depth(h, variant)
        sub = out / f"h{h}"
        sub.mkdir(exist_ok=True)
        write_sweep(sub, res)
        res.times["depth_total_s"] = time.perf_counter() - t0
        _save_result(h, res, tag)
        results[h] = res
        print(f"H = {h} m: {res.speed_kmh.size} scenarios in {res.times['depth_total_s']:.0f} s",
              flush=True)
    wall = time.perf_counter() - t_all

    # Fig. 11: peak acceleration against distance at every depth
    ref = results[depths[0]]
    n_line = ref.prep.soil.n_line
    y = np.asarray(ref.prep.greens.receiver_y[:n_line])
    fig11 = []
    for v in SPEEDS:
        for c in (1, 6):
            curves = {}
            for h, res in sorted(results.items()):
                m = _means(res, "peak_a_z_m_s2", slice(0, n_line))
                curves[f"H = {h} m"] = m[(v, c)]
            name = f"fig11_{v:g}kmh_class{c}.png"
            figures.profile(y, curves, "distance from the tunnel axis [m]",
                            "peak vertical acceleration [m/s$^2$]", out / name, hline=0.04,
                            title=f"{v:g} km/h, AAR class {c} (mean of {SEEDS} seeds)")
            fig11.append(name)
    # CSV behind Fig. 11 (and Figs. 7, 8, 10: per depth, speed, class, receiver, seed mean)
    from vtts_jax.report.tables import write_csv

    rows = {k: [] for k in ("depth_m", "speed_kmh", "track_class", "y_m", "y_over_H",
                            "peak_a_z_m_s2", "peak_v_z_m_s", "vlz_max_db_re_1e-6_m_s2",
                            "vdb_max_db_re_2.54e-8_m_s")}
    for h, res in sorted(results.items()):
        ms = {k: _means(res, k, slice(0, n_line)) for k in list(rows)[5:]}
        for v, c in ms["peak_a_z_m_s2"]:
            for i in range(n_line):
                rows["depth_m"].append(h)
                rows["speed_kmh"].append(v)
                rows["track_class"].append(c)
                rows["y_m"].append(y[i])
                rows["y_over_H"].append(y[i] / h)
                for k in list(rows)[5:]:
                    rows[k].append(ms[k][(v, c)][i])
    write_csv(out / "seed_means.csv", rows)

    # the paper's claims against the model
    claims = []
    counts = np.array([trend_counts(_means(res, "peak_a_z_m_s2", 0))
                       for res in results.values()]).sum(axis=0)
    n_up, n_classes, n_cl, n_speeds = (int(x) for x in counts)
    claims.append(("speed up => amplitude up (peak a_z above the tunnel, each depth and class)",
                   f"{n_up} of {n_classes} (depth, class) pairs increase monotonically with "
                   "speed"))
    claims.append(("better track (AAR class 1 -> 6) => smaller amplitude",
                   f"{n_cl} of {n_speeds} (depth, speed) pairs decrease monotonically from class "
                   "1 to 6"))
    if len(results) > 1:
        n_d = n_all = 0
        hs = sorted(results)
        for v in SPEEDS:
            for c in CLASSES:
                vals = [_means(results[h], "peak_a_z_m_s2", 0)[(v, c)] for h in hs]
                n_all += 1
                n_d += all(b < a for a, b in zip(vals, vals[1:], strict=False))
        claims.append(("deeper tunnel => smaller amplitude above it",
                       f"{n_d} of {n_all} (speed, class) pairs decrease monotonically with H "
                       f"({', '.join(map(str, hs))} m)"))
    h13 = results.get(13, ref)
    H = h13.prep.soil.tunnel_depth
    zl = []
    for v in SPEEDS:
        for c in (1, 6):
            p = _means(h13, "peak_a_z_m_s2", slice(0, n_line))[(v, c)]
            z = amplification_zones(y, p)
            zl.append(f"{v:g} km/h class {c}: " + (", ".join(f"{a / H:.2f}-{b / H:.2f} H"
                                                            for a, b, _ in z) or "none"))
    claims.append((f"amplification zone within 0.4-1.4 H (H = {H:g} m)", "; ".join(zl)))
    beyond = y > 1.4 * H
    pk = h13.metrics["peak_a_z_m_s2"][:, :n_line][:, beyond]
    seed_means = _means(h13, "peak_a_z_m_s2", slice(0, n_line)).values()
    claims.append(("below 0.04 m/s^2 beyond 1.4 H",
                   f"max over all {h13.speed_kmh.size} scenarios beyond 1.4 H: "
                   f"{pk.max():.3g} m/s^2; largest seed mean: "
                   f"{max(float(a[beyond].max()) for a in seed_means):.3g} m/s^2"))

    timings = {h: {"greens_fe_s": r.prep.greens.info.get("wall_s"),
                   "greens_record_s": r.prep.greens.info.get("record_length_s"),
                   "greens_energy_ratio": r.prep.greens.info.get("energy_ratio_at_end"),
                   "greens_damping": r.prep.greens.info.get("damping"),
                   "greens_beta_applied_fraction_of_elements":
                       r.prep.greens.info.get("beta_applied_fraction_of_elements"),
                   "n_elements": r.prep.soil.mesh.n_elements, **r.times}
               for h, r in results.items()}
    (out / "timings.json").write_text(json.dumps(timings, indent=2, default=float) + "\n")
    _write_markdown(results, claims, timings, fig11, wall, out, variant, load_note)
    return 0


def record_check_lines(results) -> list[str]:
    """The report's record-check section: per depth and band of the valid band, the share of
    (scenario, line receiver) whose band level the check flags (docs/response.md, "Is the
    record long enough?"), and the bands flagged above the tunnel in any scenario."""
    lines = ["## The record check", "",
             "Each scenario superposed again with the Green's records cut at 0.75 and 0.875 of "
             "their length; a band whose level moves by more than 1 dB is flagged (the defaults "
             "of `[metrics] record_check_cuts` and `record_check_tol_db`; "
             "`resolved_by_record = false` in `sweep_spectra.csv`). Share of the (scenario, "
             "surface receiver) pairs flagged, per band of the valid band:", ""]
    checked = {h: r for h, r in results.items() if "resolved_by_record" in r.spectra}
    if not checked:
        return lines[:2] + ["Not recorded: these metrics were computed before the record "
                            "check (rerun the study's superposition to get it).", ""]
    ref = next(iter(checked.values()))
    in_band = np.asarray(ref.spectra["valid"], bool)
    f_nom = np.asarray(ref.spectra["f_nominal_hz"])[in_band]
    lines += ["| H [m] | " + " | ".join(f"{f:g}" for f in f_nom) + " | flagged above the "
              "tunnel [Hz] |", "|---" * (f_nom.size + 2) + "|"]
    for h, r in sorted(checked.items()):
        n_line = r.prep.soil.n_line
        ok = np.asarray(r.spectra["resolved_by_record"], bool)[:, :n_line][..., in_band]
        share = 1.0 - ok.mean(axis=(0, 1))
        above = f_nom[~ok[:, 0].all(axis=0)]
        lines.append(f"| {h} | " + " | ".join(f"{x:.0%}" for x in share) + " | "
                     + (", ".join(f"{f:g}" for f in above) or "none") + " |")
    missing = sorted(set(results) - set(checked))
    if missing:
        lines += ["", f"H = {', '.join(map(str, missing))} m: not recorded (metrics from "
                  "before the record check)."]
    return lines + [""]


def _write_markdown(results, claims, timings, fig11, wall, out, variant, load_note=None):
    ref = next(iter(results.values()))
    g = ref.prep.greens
    fmax = float(np.min(ref.metrics["fmax_valid_hz"]))
    lines = [
        f"# The paper's Section 4 study{variant.title()}, by superposition",
        "",
        f"`python benchmarks/paper_study.py{variant.arguments(sorted(results))}` (Green's "
        "functions: "
        "`--stage greens`; cached). "
        f"Configs `configs/paper/h{{9,13,17,21}}.toml`{variant.changes()} meshed as half models "
        "(y >= 0, exact for "
        "the symmetric rail pair), their PML, the 6-car type-B train of `configs/forces.toml` "
        f"at {', '.join(f'{v:g}' for v in SPEEDS)} km/h on AAR classes 1-6, {SEEDS} irregularity "
        "seeds each (the mean and the seeds' spread are reported), receivers every 2 m from "
        f"the tunnel axis to the unabsorbed edge ({g.receiver_y.max():g} m), peak maps "
        "+-20 m along the track. Every history is high-passed at 1 Hz (docs/response.md). "
        f"Metrics: docs/metrics.md; the mesh resolves up to {fmax:.0f} Hz (the valid band, "
        "docs/response.md).",
        "",
    ]
    if variant.damping == "constant_q":
        lines += ["**Constant Q with the configs' PML** (the layer relaxes with the body: "
                  "docs/soil_attenuation.md, \"With the PML\"). The comparison with the hex8 "
                  "study and the Green's tails are in docs/paper_study_sem.md.", ""]
    lines += [
        "## The paper's claims and what the model gives",
        "",
        "| the paper says | this model gives |",
        "|---|---|",
    ]
    lines += [f"| {a} | {b} |" for a, b in claims]
    lines += ["", "## Where the model and the paper differ", ""]
    n_line = ref.prep.soil.n_line
    y = np.asarray(ref.prep.greens.receiver_y[:n_line])
    for h, r in sorted(results.items()):
        m = _means(r, "peak_a_z_m_s2", slice(0, n_line))
        p = m[(80.0, 1)]
        i_max = int(np.argmax(p))
        i_min = int(np.argmin(p[: i_max + 1])) if i_max else 0
        if i_max == 0:
            far = np.flatnonzero(y > 1.4 * h)
            i_far = int(far[np.argmax(p[far])]) if far.size else 0
            lines.append(
                f"- H = {h} m, 80 km/h, class 1 (seed mean): the largest peak acceleration is "
                f"above the tunnel ({p[0]:.3g} m/s²); beyond 1.4 H the largest is at y = "
                f"{y[i_far]:g} m ({y[i_far] / h:.2f} H, {p[i_far]:.3g} m/s²).")
            continue
        lines.append(
            f"- H = {h} m, 80 km/h, class 1 (seed mean): the largest peak acceleration is at "
            f"y = {y[i_max]:g} m ({y[i_max] / h:.2f} H, {p[i_max]:.3g} m/s²), not above the "
            f"tunnel ({p[0]:.3g} m/s²); the lowest before it at y = {y[i_min]:g} m "
            f"({p[i_min]:.3g} m/s²).")
    missing = [d for d in (9, 13, 17, 21) if d not in results]
    lines += [
        "- The paper has the peak above the tunnel, decaying after 0.4 H with local "
        "amplification zones within 0.4-1.4 H and less than 0.04 m/s² beyond 1.4 H. This model "
        "has its zones farther out and larger amplitudes there. " + (
            "That the minimum and the "
            "second maximum fall at similar distances in metres at different depths (the items "
            "above), not at similar y / H, points to the model (the "
            "cross-section mesh's O-grid transition, a reflection from the y-side absorbing "
            "layer at the low frequencies where the PML absorbs least, or the top layer, whose "
            "1 m elements break the Cs / (6 fmax) rule at 40 Hz: 0.82 m allowed) rather than to "
            "the tunnel; which one was not measured." if variant.hex8 else
            "The far maximum is there on spectral elements too, so it is not the hex8 mesh's "
            "dispersion; docs/paper_study_sem.md compares the studies.") +
        " The paper's own receivers, soil "
        "damping and infinite elements are not fully specified either (its Figure 3 is not in "
        "the text), so the absolute levels are not comparable one to one.",
        "- The trends the paper states (faster, rougher, shallower: more vibration above the "
        "tunnel): the table gives how many (depth, speed, class) cases follow each.",
    ]
    if missing:
        lines.append(
            f"- Not computed: H = {', '.join(map(str, missing))} m; `python "
            f"benchmarks/paper_study.py{variant.arguments()}` computes what is "
            "missing and reuses the rest from the cache.")
    lines += ["", "Seed spread (max over speed and class of (max - min) / mean of the peak "
              "acceleration above the tunnel): " + ", ".join(
                  f"H = {h} m: {_spread(r, 'peak_a_z_m_s2', 0):.0%}" for h, r in
                  sorted(results.items())) + ".", ""]
    lines += record_check_lines(results)
    lines += ["## Figures", ""]
    for h in sorted(results):
        lines.append(f"### H = {h} m")
        lines.append("")
        for f in ("peak_a_vs_speed.png", "peak_v_vs_speed.png", "peak_a_vs_distance_60kmh.png",
                  "peak_a_vs_distance_80kmh.png", "peak_a_vs_distance_100kmh.png",
                  "vlz_vs_distance_80kmh.png", "map_80kmh_class1.png", "map_80kmh_class6.png"):
            if (out / f"h{h}" / f).exists():
                lines.append(f"![{f}]({out.name}/h{h}/{f})")
        lines.append("")
        lines.append(f"CSV: `{out.name}/h{h}/sweep.csv` (every scenario and receiver), "
                     "`sweep_spectra.csv`, `sweep_map.csv`.")
        lines.append("")
    lines += ["### Fig. 11: depths compared", ""]
    lines += [f"![{f}]({out.name}/{f})" for f in fig11]
    lines += ["", f"CSV behind Figs. 7, 8, 10, 11: `{out.name}/seed_means.csv`.", "",
              "## Wall time of every stage", "",
              "| H [m] | elements | Green's FE run [s] | record [s] | track model [s] | "
              "superposition [s] | metrics [s] |", "|---|---|---|---|---|---|---|"]
    for h, t in sorted(timings.items()):
        lines.append(
            f"| {h} | {t['n_elements']} | {t['greens_fe_s'] or 0:.0f} | "
            f"{t['greens_record_s']:.3f} | {t['track_s']:.0f} | {t['superposition_s']:.0f} | "
            f"{t['metrics_s']:.0f} |")
    total = sum(t.get("depth_total_s", 0.0) for t in timings.values())
    greens = sum(t["greens_fe_s"] or 0.0 for t in timings.values())
    n_sc = sum(r.speed_kmh.size for r in results.values())
    lines += ["", f"All {n_sc} scenarios of the {len(timings)} depths (track model, "
              f"superposition, metrics, figures; after the Green's runs): {total:.0f} s; the "
              f"Green's runs: {greens:.0f} s. The track forces are computed once and reused for "
              "every depth (same train, layout and reach). Each figure is from the run that "
              "produced the cached result, on the shared 2-core machine ("
              + (load_note or "what ran beside it is not recorded") + ")" +
              f". `{out.name}/timings.json` has every figure.",
              ""]
    out.with_suffix(".md").write_text("\n".join(lines))
