"""``vtts calibrate CONFIG --data FILE --out DIR``: fit soil parameters to measured FRFs.

CONFIG is a soil config (the tables of ``vtts soil``: one ``[[loads.point]]``, the broadband
pulse, and ``[[receivers]]`` named as the data's points) plus a ``[calibration]`` table:

* ``[[calibration.parameters]]``: material, name (cs | cp | nu | rho | xi), lower, upper, start;
* ``band = [f_lo, f_hi]`` [Hz] of the misfit (inside the model's band [2 / time.duration,
  mesh.fmax_hz]); ``points`` (data points used; default all), ``point_weights = {A = 1.0}``;
* ``misfit = "log" | "complex"``, ``phase_weight`` (log misfit);
* ``gradient = "reverse" | "forward"`` (default reverse; see :mod:`.fit`);
  ``optimiser = "lbfgs" | "adam"``, ``iterations``, ``tol``, ``gtol``,
  ``learning_rate`` (adam), ``memory_size``, ``max_linesearch_steps`` (lbfgs);
  ``uncertainty = true``.

Everything is validated before anything compiles; a bad value is a ConfigError naming the key
(or the data file's column), the value and the allowed range (exit status 2).

Files in DIR: ``history.csv`` (iteration, loss, parameters, gradient norm; rewritten after every
iteration), ``state.npz`` (the optimiser's state after the last finished iteration: run again
with ``--resume`` to continue), ``frf.csv`` (the calibrated model's FRFs on the data's
frequencies inside the model's band, the data's format), ``frf_initial.csv``,
``calibrated.toml`` (the config with the fitted materials and without [calibration]: ``vtts
soil calibrated.toml --out ...`` runs it), ``summary.json`` (estimates, std, correlations, loss
and dB errors before and after), ``config.resolved.json``, ``loss.png``, ``frf.png``.
A Ctrl-C keeps history.csv and state.npz as they were after the last finished iteration.
"""

from __future__ import annotations

import copy
import csv
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.calibrate.config import check_setup, parse_calibration
from vtts_jax.calibrate.data import FRFData, read_frf_csv, write_frf_csv
from vtts_jax.calibrate.misfit import error_db, phase_error_deg
from vtts_jax.calibrate.optimise import Optimiser
from vtts_jax.calibrate.tomlw import dumps
from vtts_jax.config import (
    load_toml,
)
from vtts_jax.io import atomic_path, save_figure, write_json


def optimiser_of(c: Mapping[str, Any]) -> Optimiser:
    return Optimiser(method=c["optimiser"], iterations=c["iterations"], tol=c["tol"],
                     gtol=c["gtol"], learning_rate=c["learning_rate"],
                     memory_size=c["memory_size"],
                     max_linesearch_steps=c["max_linesearch_steps"])


def _write_history(path: Path, labels: list[str], history: list[dict]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["iteration", "loss", *labels, "grad_norm", "wall_s"])
        for h in history:
            w.writerow([h["iteration"], f"{h['loss']:.9e}", *(f"{v:.9g}" for v in h["theta"]),
                        f"{h['grad_norm']:.6e}", f"{h.get('wall_s', 0.0):.3f}"])


def calibrated_config(cfg: Mapping[str, Any], model, theta: np.ndarray) -> dict[str, Any]:
    """The config without [calibration], every material in SI (E, nu, rho, xi) with theta."""
    out = copy.deepcopy({k: v for k, v in cfg.items() if k != "calibration"})
    mats = model.materials(theta).to_dicts()
    out.setdefault("materials", {})
    for name in cfg.get("materials", {}):
        out["materials"][name] = mats[name]
    return out


def run_calibrate(config_path: str | Path, data_path: str | Path, out_dir: str | Path,
                  progress: bool = True, resume: bool = False) -> Path:
    """Run a calibration config against an FRF csv; see the module docstring."""
    import jax
    import jax.numpy as jnp

    from vtts_jax.calibrate.fit import calibrate
    from vtts_jax.calibrate.model import FRFModel
    from vtts_jax.soil.mesh.config import parse_geometry, resolved_geometry
    from vtts_jax.soil.run_config import parse_run, resolved_run

    config_path = Path(config_path)
    cfg = load_toml(config_path)
    cal = parse_calibration(cfg)
    data = read_frf_csv(data_path)
    params, data_used, freqs = check_setup(cfg, cal, data, config_path.parent)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    model = FRFModel(cfg, params, freqs, base_dir=config_path.parent)
    setup_s = time.perf_counter() - t0
    labels = [p.label for p in params]
    soil = {k: v for k, v in cfg.items() if k != "calibration"}
    resolved = resolved_geometry(parse_geometry(soil, base_dir=config_path.parent))
    resolved.update(resolved_run(parse_run(soil)))
    resolved["calibration"] = {**cal, "parameters": [p.__dict__ for p in params]}
    resolved["derived"] = {
        "dt": model.dt, "dt_stable_at_bounds": model.solver.dt_stable, "n_steps": model.n_steps,
        "symmetry_factor": model.symmetry_factor, "model_band_hz": list(model.band),
        "time_step_from": "the stiffest corner of the bounds", "corner_materials":
            model.corner_materials.to_dicts(), "n_elements": model.mesh.n_elements,
        "modelled_frequencies_hz": list(freqs),
    }
    write_json(out / "config.resolved.json", resolved)
    history: list[dict] = []

    def cb(rec: dict) -> None:
        with jax.enable_x64(model.float64):
            th = np.asarray(model.transform.to_physical(jnp.asarray(rec["z"], model.dtype)))
        rec["theta"] = th.astype(float)
        history.append(rec)
        _write_history(out / "history.csv", labels, history)
        if progress:
            vals = ", ".join(f"{lab}={v:.6g}" for lab, v in zip(labels, th, strict=True))
            print(f"vtts calibrate: iter {rec['iteration']:3d} loss {rec['loss']:.6e} "
                  f"|g| {rec['grad_norm']:.3e} {vals} ({rec['wall_s']:.1f} s)", flush=True)

    t1 = time.perf_counter()
    res = calibrate(model, data_used, params, optimiser_of(cal), band=tuple(cal["band"]),
                    point_weights=cal["point_weights"], misfit_kind=cal["misfit"],
                    phase_weight=cal["phase_weight"], state_path=out / "state.npz",
                    resume=resume, callback=cb, uncertainty=cal["uncertainty"],
                    gradient=cal["gradient"])
    fit_s = time.perf_counter() - t1
    if res.history and "theta" not in res.history[0]:
        # resumed: earlier iterations come from the state file
        for h in res.history:
            if "theta" not in h:
                with jax.enable_x64(model.float64):
                    h["theta"] = np.asarray(model.transform.to_physical(
                        jnp.asarray(h["z"], model.dtype)), float)
    final = dict(iteration=len(res.history), loss=res.loss, theta=res.theta,
                 grad_norm=float("nan"), wall_s=0.0)
    _write_history(out / "history.csv", labels, [*res.history, final])
    write_frf_csv(out / "frf.csv", FRFData(freqs, data_used.points, data_used.y, res.h))
    write_frf_csv(out / "frf_initial.csv", FRFData(freqs, data_used.points, data_used.y, res.h0))
    with atomic_path(out / "calibrated.toml") as tmp, open(tmp, "w") as fh:
        fh.write("# written by vtts calibrate: the config with the fitted materials\n")
        fh.write(dumps(calibrated_config(cfg, model, res.theta)))
    w = res.info["weights"]
    band = w.max(axis=0) > 0
    summary = _summary(res, labels, data_used, freqs, band, setup_s, fit_s, model)
    write_json(out / "summary.json", summary)
    _figures(res, data_used, freqs, band, out)
    return out


def _db_stats(h, d, band):
    e = error_db(h[:, band], d[:, band])
    ph = phase_error_deg(h[:, band], d[:, band])
    return dict(db_rms=np.sqrt(np.mean(e**2, axis=1)), db_max=np.abs(e).max(axis=1),
                phase_rms_deg=np.sqrt(np.mean(ph**2, axis=1)))


def _summary(res, labels, data, freqs, band, setup_s, fit_s, model) -> dict:
    unc = res.uncertainty
    est = {}
    for i, lab in enumerate(labels):
        est[lab] = dict(start=float(res.theta0[i]), estimate=float(res.theta[i]),
                        std=float(unc["std"][i]) if unc else None,
                        lower=model.params[i].lower, upper=model.params[i].upper)
    before = _db_stats(res.h0, data.h, band)
    after = _db_stats(res.h, data.h, band)
    return {
        "parameters": labels,
        "estimates": est,
        "correlations": unc["corr"] if unc else None,
        "covariance": unc["cov"] if unc else None,
        "gauss_newton": {k: unc[k] for k in ("s2", "n_residuals", "cond")} if unc else None,
        "loss_initial": res.loss0,
        "loss_final": res.loss,
        "iterations": len(res.history),
        "stop_reason": res.stop_reason,
        "points": data.points,
        "band_frequencies_hz": freqs[band],
        "error_db_initial": {p: dict(rms=before["db_rms"][i], max=before["db_max"][i],
                                     phase_rms_deg=before["phase_rms_deg"][i])
                             for i, p in enumerate(data.points)},
        "error_db_final": {p: dict(rms=after["db_rms"][i], max=after["db_max"][i],
                                   phase_rms_deg=after["phase_rms_deg"][i])
                           for i, p in enumerate(data.points)},
        "dt": model.dt, "n_steps": model.n_steps, "n_elements": model.mesh.n_elements,
        "setup_time_s": setup_s, "fit_time_s": fit_s,
        "peak_rss_mb": _peak_rss_mb(),
    }


def _peak_rss_mb() -> float | None:
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    except ImportError:  # not on every OS
        return None


def _figures(res, data, freqs, band, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    losses = [h["loss"] for h in res.history] + [res.loss]
    ax.semilogy(range(len(losses)), losses, "o-")
    ax.set_xlabel("iteration")
    ax.set_ylabel("misfit")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, out / "loss.png", dpi=110)
    plt.close(fig)

    n = len(data.points)
    fig, axes = plt.subplots(3, n, figsize=(5 * n, 9), squeeze=False, sharex=True)
    for j, p in enumerate(data.points):
        for h, lab, st in ((data.h[j], "data", "k-"), (res.h0[j], "initial", "b--"),
                           (res.h[j], "calibrated", "r-")):
            axes[0, j].semilogy(freqs, np.abs(h), st, label=lab)
            axes[1, j].plot(freqs, np.degrees(np.unwrap(np.angle(h))), st, label=lab)
        for h, lab, st in ((res.h0[j], "initial", "b--"), (res.h[j], "calibrated", "r-")):
            axes[2, j].plot(freqs, error_db(h, data.h[j]), st, label=lab)
        axes[0, j].set_title(f"point {p}")
        axes[0, j].set_ylabel("|H| [m/N]")
        axes[1, j].set_ylabel("phase [deg]")
        axes[2, j].set_ylabel("error [dB]")
        axes[2, j].set_xlabel("f [Hz]")
        for a in axes[:, j]:
            a.axvspan(freqs[band].min(), freqs[band].max(), color="0.9", zorder=-1)
            a.grid(alpha=0.3)
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "frf.png", dpi=110)
    plt.close(fig)
