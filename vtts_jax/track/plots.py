"""Figures of the vehicle-track results (matplotlib, Agg)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vtts_jax.io import save_figure  # noqa: E402


def force_history_figure(t, wheel_force, static_load, title: str = "", wheels=(0,),
                         stats_start: float | None = None):
    """A figure like the paper's Fig. 2: wheel-rail force [kN] against time [s]."""
    fig, ax = plt.subplots(figsize=(8, 3.6), constrained_layout=True)
    t = np.asarray(t)
    wf = np.asarray(wheel_force)
    for w in wheels:
        ax.plot(t, wf[w] / 1e3, lw=0.7, label=f"wheel {w + 1}")
    ax.axhline(float(static_load) / 1e3, color="k", lw=0.8, ls="--", label="static load")
    if stats_start is not None:
        ax.axvspan(t[0], stats_start, color="0.9", zorder=0, label="start-up (excluded)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("wheel-rail force [kN]")
    ax.set_title(title)
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def speeds_figure(curves, static_load, title: str = ""):
    """Fig. 2 of the paper: one wheel's force history per speed; ``curves`` is a list of
    (label, t [s], force [N])."""
    fig, axes = plt.subplots(len(curves), 1, figsize=(8, 1.9 * len(curves)), sharex=True,
                             constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (label, t, f) in zip(axes, curves, strict=True):
        ax.plot(np.asarray(t), np.asarray(f) / 1e3, lw=0.6)
        ax.axhline(float(static_load) / 1e3, color="k", lw=0.6, ls="--")
        ax.set_ylabel("kN")
        ax.set_title(label, fontsize=9)
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def save(fig, path) -> None:
    save_figure(fig, path, dpi=130)
    plt.close(fig)
