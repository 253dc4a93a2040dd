"""``report.md`` of a ``vtts run``: every number with its unit and reference."""

from __future__ import annotations

from typing import Any

import numpy as np


def _f(v: float, fmt: str = ".3g") -> str:
    return format(float(v), fmt)


def record_check_line(rc: dict[str, Any] | None) -> str:
    """The report's line on the record check (docs/response.md, "Is the record long enough?")."""
    if not rc or not rc.get("checked"):
        why = (rc or {}).get("why_not", "not run")
        return f"- Record check: not run ({why})."
    cuts = ", ".join(f"{c:g}" for c in rc["cuts"])
    above = rc["unresolved_bands_hz_above_tunnel"]
    anywhere = rc["unresolved_bands_hz_any_receiver"]
    bands = lambda fs: ", ".join(f"{f:g}" for f in fs) + " Hz"  # noqa: E731
    verdict = ("every band of the valid band settled at every receiver" if not anywhere else
               f"flagged above the tunnel: {bands(above) if above else 'none'}; at some "
               f"receiver: {bands(anywhere)}")
    return (f"- Record check (the passage superposed again with the Green's records cut at "
            f"{cuts} of their {rc['greens_record_s']:.3g} s; a band moving by more than "
            f"{rc['tol_db']:g} dB is flagged `resolved_by_record = false` in spectra.csv): "
            f"{verdict}.")


def run_report(summary: dict[str, Any], prep, cols: dict[str, np.ndarray],
               spec: dict[str, np.ndarray], names: list[str], n_line: int) -> str:
    sc = summary["scenario"]
    g = summary["greens"]
    H = prep.soil.tunnel_depth
    T = prep.track_cfg["simulation"]["output_interval"]
    if g is not None:
        fe = (f"- Green's functions of the FE model ({prep.soil.mesh.n_elements} elements, "
              f"{prep.soil.absorbing.kind if prep.soil.absorbing.enabled else 'no'} absorbing "
              f"layer): record {_f(g['record_length_s'])} s (energy left "
              f"{_f(g['energy_ratio_at_end'], '.1e')} of its peak), "
              f"{'reused from the cache' if g['reused'] else 'computed'}: `{g['file']}`.\n"
              "- Receiver histories by superposition over every fastener of both rails "
              "(docs/response.md).")
    else:
        fe = (f"- Direct mode: the fastener forces applied inside the FE time loop "
              f"({prep.soil.mesh.n_elements} elements, {summary['direct']['steps']} steps of "
              f"{summary['direct']['dt_soil']:.4g} s).")
    fmax = prep.soil.fmax_valid_hz
    vb = prep.soil.valid_band
    why = vb.text() if vb is not None else "`[mesh] fmax_hz`"
    lines = [
        "# Ground vibration of a train passage",
        "",
        f"Scenario: {sc['speed_kmh']:g} km/h, AAR class {sc['track_class']}, seed {sc['seed']}; "
        f"{prep.track_cfg['train']['n_cars']}-car train; tunnel centre depth "
        f"H = {H:g} m." if H else "",
        "",
        "## How it was computed",
        "",
        f"- Vehicle–track model (Zhai method, {prep.track_cfg['simulation']['method']} "
        f"integration): {summary['passage']['duration_s']:g} s of passage, forces every "
        f"{T:g} s.",
        fe,
        f"- Every history high-passed at {prep.rc.metrics['highpass_hz']:g} Hz (zero phase; "
        "docs/response.md) before the metrics.",
        f"- Valid band: the mesh resolves up to **{fmax:.3g} Hz** ({why}); 1/3-octave "
        "bands above it are computed but flagged (`valid_in_mesh_band = false` in "
        "spectra.csv).",
        record_check_line(summary.get("record_check")),
        "",
        "## Above the tunnel (y = 0)",
        "",
        "| quantity | value | unit / reference |",
        "|---|---|---|",
    ]
    above = [
        ("peak vertical acceleration", "peak_a_z_m_s2", "m/s²"),
        ("peak vertical velocity", "peak_v_z_m_s", "m/s"),
        ("VLz,max", "vlz_max_db_re_1e-6_m_s2", "dB re 1e-6 m/s²"),
        ("VdB (max 1 s RMS velocity)", "vdb_max_db_re_2.54e-8_m_s", "dB re 2.54e-8 m/s"),
        ("VDV (Wk, z)", "vdv_z_m_s1.75", "m/s^1.75"),
        ("max 1 s RMS vertical acceleration", "rms_a_z_max_1s_m_s2", "m/s²"),
    ]
    for label, k, unit in above:
        if k in cols:
            lines.append(f"| {label} | {_f(cols[k][0][0])} | {unit} |")
    lines += ["", "## Along the surface", "",
              "| receiver | y [m] | y/H | peak a_z [m/s²] | peak v_z [m/s] | VLz,max [dB re "
              "1e-6 m/s²] | VdB [dB re 2.54e-8 m/s] |", "|---|---|---|---|---|---|---|"]
    y = prep.soil.setup.receiver_y
    for i, name in enumerate(names):
        yh = f"{y[i] / H:.2f}" if H else ""
        lines.append(
            f"| {name} | {y[i]:g} | {yh} | {_f(cols['peak_a_z_m_s2'][0][i])} | "
            f"{_f(cols['peak_v_z_m_s'][0][i])} | {_f(cols['vlz_max_db_re_1e-6_m_s2'][0][i], '.1f')}"
            f" | {_f(cols['vdb_max_db_re_2.54e-8_m_s'][0][i], '.1f')} |"
        )
    zones = summary["amplification_zones_over_H"]
    lines += [
        "",
        "Amplification zones (the peak acceleration rises with distance): "
        + (", ".join(f"{a:.2f}-{b:.2f} H" for a, b in zones) if zones else "none")
        + ".",
        "",
        "## Files",
        "",
        "`metrics.csv` (one row per receiver), `spectra.csv` (1/3-octave levels), "
        "`histories.npz`, `map.csv`, `summary.json`, `config.resolved.json`, figures "
        "`histories.png`, `peak_vs_distance.png`, `vlz_vs_distance.png`, `spectra.png`, "
        "`map_peak_acceleration.png`.",
        "",
        "Stage wall times [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in summary["stages_s"].items())
        + ".",
        "",
    ]
    return "\n".join(lines)
