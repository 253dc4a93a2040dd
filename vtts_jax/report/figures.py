"""Figures of the response stage (matplotlib, Agg, saved atomically): the paper's Figs. 7-11
equivalents and the levels it does not show."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vtts_jax.io import save_figure


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    _plt().close(fig)
    return Path(path)


def histories(t: np.ndarray, series: Mapping[str, np.ndarray], ylabel: str, path, title=""):
    """One panel of time histories (label -> (n_t,))."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for label, y in series.items():
        ax.plot(t, y, lw=0.7, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    return _save(fig, path)


def profile(x: np.ndarray, curves: Mapping[str, np.ndarray], xlabel: str, ylabel: str, path,
            title: str = "", zones: Sequence[tuple[float, float]] = (), hline: float | None = None,
            logy: bool = False):
    """Curves against distance (Fig. 10 / 11 style); ``zones`` shaded, ``hline`` dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for z0, z1 in zones:
        ax.axvspan(z0, z1, color="tab:orange", alpha=0.12, lw=0)
    for label, y in curves.items():
        ax.plot(x, y, marker="o", ms=3, lw=1, label=label)
    if hline is not None:
        ax.axhline(hline, color="k", ls="--", lw=0.8)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def speed_trend(speeds: np.ndarray, curves: Mapping[str, np.ndarray], ylabel: str, path,
                title: str = ""):
    """Values against train speed, one curve per track class (Figs. 7-8 style)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, y in curves.items():
        ax.plot(speeds, y, marker="s", lw=1, label=label)
    ax.set_xlabel("train speed [km/h]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def surface_map(x: np.ndarray, y: np.ndarray, values: np.ndarray, label: str, path,
                title: str = "", mirror: bool = True):
    """Contours of ``values`` (n_x, n_y) over the surface (Fig. 9 style); ``mirror`` shows the
    other side of the (symmetric) tunnel too."""
    plt = _plt()
    v = np.asarray(values)
    yy = np.asarray(y)
    if mirror and yy[0] == 0:
        yy = np.concatenate([-yy[:0:-1], yy])
        v = np.concatenate([v[:, :0:-1], v], axis=1)
    ratio = float(np.ptp(x)) / max(float(np.ptp(yy)), 1e-9)
    fig, ax = plt.subplots(figsize=(float(np.clip(2.0 + 4.5 * ratio, 4.0, 12.0)), 4.8))
    cs = ax.contourf(x, yy, v.T, levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=label)
    ax.set_xlabel("x along the track [m]")
    ax.set_ylabel("y across [m]")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def band_spectra(f: np.ndarray, levels: Mapping[str, np.ndarray], valid: np.ndarray, ylabel: str,
                 path, title: str = "", unresolved: np.ndarray | None = None):
    """1/3-octave levels against band centre frequency; bands outside the valid band shaded,
    bands that ``unresolved`` (n_b,) marks (the record check, docs/response.md) hatched."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    f = np.asarray(f)
    bad = ~np.asarray(valid, bool)
    if bad.any():
        ax.axvspan(f[bad].min() / 2 ** (1 / 6), f[bad].max() * 2 ** (1 / 6), color="0.85",
                   label="above the mesh's band")
    short = np.zeros(f.size, bool) if unresolved is None else np.asarray(unresolved, bool) & ~bad
    for k, fb in enumerate(f[short]):
        ax.axvspan(fb / 2 ** (1 / 6), fb * 2 ** (1 / 6), facecolor="none", edgecolor="0.6",
                   hatch="//", lw=0, label="not resolved by the Green's record" if k == 0 else None)
    for label, y in levels.items():
        ax.semilogx(f, y, marker="o", ms=3, lw=1, label=label)
    ax.set_xlabel("1/3-octave band centre [Hz]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _save(fig, path)
