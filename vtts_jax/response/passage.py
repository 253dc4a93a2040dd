"""A train passage: track-model forces for each scenario, then receiver histories by superposition.

Layout (track coordinates, x along the rail from its start): the train starts at rest in static
equilibrium with its front at ``margin + L_train`` and runs in +x. The monitoring cross-section
(output x = 0) is put at

    x_r = margin + L_train + reach + v_max t_settle + map_half

so that at t = 0 every wheel is farther than the Green's functions' reach from every receiver
section (the start-up transient of the track model, ``t_settle``, is over before the train comes
within reach), and the track model runs

    duration = (L_train + 2 reach + 2 map_half) / v_min + 2 t_settle

so that the last wheel has passed every receiver section by more than the reach: the record is
the whole passage (enter, pass, leave). A sweep over speeds uses the slowest speed's duration
and the fastest speed's rail length for every scenario (one compiled track model; vmap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.response.greens import Greens
from vtts_jax.response.superpose import plane_weights, receiver_histories


@dataclass
class TrackForces:
    """Fastener forces of a batch of scenarios (what ``vtts forces`` produces).

    t: (n_t,) [s]; fastener_force: (B, n_s, n_t) [N, + pushing the base down]; support_x: (n_s,)
    [m, track coordinates]; wheel_force: (B, n_w, n_t) [N, compression +]; speed_kmh,
    track_class, seed: (B,) the scenarios; static_wheel_load [N].
    """

    t: np.ndarray
    fastener_force: np.ndarray
    support_x: np.ndarray
    wheel_force: np.ndarray
    speed_kmh: np.ndarray
    track_class: np.ndarray
    seed: np.ndarray
    static_wheel_load: float


@dataclass
class PassageLayout:
    """Where the receivers are along the track and how long the track model runs."""

    x_section: float  # [m] track x of the monitoring cross-section (output x = 0)
    map_x: np.ndarray  # (n_map,) [m] output x of the map sections (relative to x_section)
    duration: float  # [s] track-model duration
    max_speed_kmh: float
    reach: float  # [m]
    settle_time: float  # [s]
    train_length: float  # [m]
    notes: list[str] = field(default_factory=list)


def passage_layout(track_cfg: dict[str, Any], reach: float, speeds_kmh, response: dict,
                   element_size: float) -> PassageLayout:
    """The layout of the module docstring for a resolved track config."""
    si, ve = track_cfg["simulation"], track_cfg["vehicle"]
    v_min, v_max = min(speeds_kmh) / 3.6, max(speeds_kmh) / 3.6
    settle = si["stats_start"] if response["settle_time"] == "auto" else response["settle_time"]
    l_train = track_cfg["train"]["n_cars"] * ve["car_length"]
    half = response["map_x_half_length"] if response["map"] else 0.0
    step = response["map_x_step"]
    n_half = int(math.floor(half / step + 1e-9))
    map_x = step * np.arange(-n_half, n_half + 1)
    half = float(map_x.max(initial=0.0))
    x_sec = si["margin"] + l_train + reach + v_max * settle + half
    x_sec = math.ceil(x_sec / element_size) * element_size
    T = si["output_interval"]
    duration = (l_train + 2 * reach + 2 * half) / v_min + 2 * settle
    duration = math.ceil(duration / T - 1e-9) * T
    return PassageLayout(
        x_section=x_sec, map_x=map_x, duration=duration, max_speed_kmh=max(speeds_kmh),
        reach=reach, settle_time=settle, train_length=l_train,
    )


def resolve_track(track_user: dict[str, Any], layout_fn, speeds_kmh) -> tuple[dict, Any]:
    """Resolve the track config twice: once to learn the train, once with the passage's
    duration and rail length. ``layout_fn(cfg) -> PassageLayout``."""
    import copy

    from vtts_jax.track import config as tc

    user = copy.deepcopy(track_user)
    cfg0 = tc.resolve(user)
    layout = layout_fn(cfg0)
    sim = user.setdefault("simulation", {})
    given = sim.get("duration")
    if given is not None and given < layout.duration - 1e-9:
        raise ConfigError(
            f"config key 'simulation.duration' = {given!r} s is too short for the whole passage: "
            f"allowed [{layout.duration:g}, inf) s (or leave it out: vtts run sets it)"
        )
    if given is None:
        sim["duration"] = layout.duration
    else:
        layout.duration = float(given)
    sim["max_speed_kmh"] = max(sim.get("max_speed_kmh", 0.0), layout.max_speed_kmh)
    cfg = tc.resolve(user)
    return cfg, layout


def run_track(model, speeds_kmh, classes, seeds, batch: int = 6, progress=None,
              log=print) -> TrackForces:
    """The track model for every scenario, vmapped in batches of ``batch``."""
    import jax
    import jax.numpy as jnp

    from vtts_jax.track.runners import simulate_batch

    speeds = np.asarray(speeds_kmh, float)
    classes = np.asarray(classes, int)
    seeds = np.asarray(seeds, int)
    ff, wf = [], []
    out = None
    for a in range(0, speeds.size, batch):
        sl = slice(a, a + batch)
        n = speeds[sl].size
        # pad the last batch to the batch size: one compiled program
        pad = batch - n if speeds.size > batch else 0
        sp = np.concatenate([speeds[sl], np.repeat(speeds[sl][-1:], pad)])
        cl = np.concatenate([classes[sl], np.repeat(classes[sl][-1:], pad)])
        sd = np.concatenate([seeds[sl], np.repeat(seeds[sl][-1:], pad)])
        keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(sd, jnp.uint32))
        out = simulate_batch(model, jnp.asarray(sp / 3.6, model.vehicle.car_body_mass.dtype
                                                if hasattr(model.vehicle.car_body_mass, "dtype")
                                                else jnp.float32),
                             jnp.asarray(cl), keys)
        f = np.asarray(out["fastener_force"])[:n]
        if not np.all(np.isfinite(f)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(f), axis=(1, 2)))[0])
            raise FloatingPointError(
                f"the track model gave non-finite fastener forces for scenario "
                f"{speeds[sl][bad]:g} km/h, class {classes[sl][bad]}, seed {seeds[sl][bad]}"
            )
        ff.append(f)
        wf.append(np.asarray(out["wheel_force"])[:n])
        if progress is not None:
            progress(a + n, speeds.size)
    # vmapped outputs carry the batch axis even where they do not depend on the scenario
    return TrackForces(
        t=np.asarray(out["t"]).reshape(-1, f.shape[-1])[0], fastener_force=np.concatenate(ff),
        support_x=np.asarray(out["support_x"]).reshape(-1, f.shape[1])[0],
        wheel_force=np.concatenate(wf), speed_kmh=speeds,
        track_class=classes, seed=seeds, static_wheel_load=float(np.asarray(
            out["static_wheel_load"]).reshape(-1)[0]),
    )


def read_track_forces(path, track_cfg: dict[str, Any], layout: PassageLayout,
                      key: str = "response.forces_file") -> TrackForces:
    """A ``forces.npz`` of ``vtts forces`` as the forces of one scenario, refused (ConfigError
    naming ``key``, the file and what is allowed) unless it is of the config's train, sampled
    at its output interval and long enough to cover the whole passage of this layout."""
    import json
    from pathlib import Path

    from vtts_jax.soil.sources.train_loads import read_forces

    f = read_forces(path, key)
    with np.load(path) as z:
        wheel = np.asarray(z["wheel_force"], float) if "wheel_force" in z.files else None
    n_cars = track_cfg["train"]["n_cars"]
    n_w = wheel.shape[0] if wheel is not None else None
    if n_w is not None and n_w != 4 * n_cars:
        raise ConfigError(
            f"config key {key!r} = {str(path)!r} holds the forces of a {n_w // 4}-car train "
            f"({n_w} wheels): allowed the forces of the config's {n_cars}-car train "
            f"({4 * n_cars} wheels; [train] n_cars)"
        )
    t = f["t"]
    T = track_cfg["simulation"]["output_interval"]
    if t.size < 2 or abs((t[1] - t[0]) - T) > 1e-6 * T:
        raise ConfigError(
            f"config key {key!r} = {str(path)!r} is sampled every {t[1] - t[0]:g} s: allowed the "
            f"config's simulation.output_interval = {T:g} s"
        )
    need_t = layout.duration
    if t[-1] < need_t - 1e-9:
        raise ConfigError(
            f"config key {key!r} = {str(path)!r} ends at t = {t[-1]:g} s: the whole passage "
            f"needs [0, {need_t:g}] s (run vtts forces with simulation.duration >= {need_t:g})"
        )
    sx = f["support_x"]
    lo = layout.x_section - layout.reach - float(np.abs(layout.map_x).max(initial=0.0))
    hi = layout.x_section + layout.reach + float(np.abs(layout.map_x).max(initial=0.0))
    if sx.min() > lo or sx.max() < hi:
        raise ConfigError(
            f"config key {key!r} = {str(path)!r} has supports at x = {sx.min():g} .. "
            f"{sx.max():g} m: the passage needs [{lo:g}, {hi:g}] m (a rail sized for "
            "simulation.max_speed_kmh and the passage's duration)"
        )
    k = int(round(need_t / T)) + 1
    summ = Path(path).with_name("summary.json")
    sc = json.loads(summ.read_text()) if summ.is_file() else {}
    return TrackForces(
        t=t[:k], fastener_force=f["fastener_force"][None, :, :k], support_x=sx,
        wheel_force=(wheel[None, :, :k] if wheel is not None else np.zeros((1, 0, k))),
        speed_kmh=np.array([float(sc.get("speed_kmh", np.nan))]),
        track_class=np.array([int(sc.get("track_class", 0))]),
        seed=np.array([int(sc.get("seed", 0))]),
        static_wheel_load=float(sc.get("static_wheel_load_N", np.nan)),
    )


@dataclass
class PassageRecord:
    """Receiver histories of a batch of scenarios (numpy, SI).

    line: {"displacement"|"velocity"|"acceleration": (B, n_rec, 3, n_t)} at the monitoring
    section's receivers (y, z: ``receiver_y``, ``receiver_z``); map: {"velocity"|
    "acceleration": (B, n_map, n_line, n_t)} vertical components at the map sections' surface
    receivers, or None. t: (n_t,) [s].
    """

    t: np.ndarray
    receiver_y: np.ndarray
    receiver_z: np.ndarray
    line: dict[str, np.ndarray]
    map_x: np.ndarray
    map: dict[str, np.ndarray] | None
    layout: PassageLayout
    forces: TrackForces
    info: dict[str, Any] = field(default_factory=dict)


def trim_supports(forces: TrackForces, layout: PassageLayout) -> TrackForces:
    """Only the supports within reach of a receiver section (plus one element): what the
    superposition reads; a sweep keeps these to reuse the forces for other soil models."""
    lo = layout.x_section + min(0.0, float(layout.map_x.min(initial=0.0))) - layout.reach - 2.0
    hi = layout.x_section + max(0.0, float(layout.map_x.max(initial=0.0))) + layout.reach + 2.0
    keep = (forces.support_x >= lo) & (forces.support_x <= hi)
    return TrackForces(
        t=forces.t, fastener_force=forces.fastener_force[:, keep], support_x=forces.support_x[keep],
        wheel_force=forces.wheel_force, speed_kmh=forces.speed_kmh,
        track_class=forces.track_class, seed=forces.seed,
        static_wheel_load=forces.static_wheel_load,
    )


def plane_forces(forces: TrackForces, element_size: float, planes: np.ndarray,
                 order: int = 1) -> np.ndarray:
    """(B, n_planes_sel, n_t) per-rail upward soil force on the node planes ``planes`` from the
    fastener forces (shape-function weights along x). Plane k = e N + j is node plane j of the
    element at track x [e h, (e + 1) h] (hex8, N = 1: plane k at track x = k h)."""
    n_all = int(planes.max()) + order + 1
    w = plane_weights(forces.support_x, 0.0, element_size, n_all, order)[planes]  # (n_sel, n_s)
    return -np.einsum("ps,bst->bpt", w, forces.fastener_force, optimize=True)


def superpose_passage(greens: Greens, forces: TrackForces, layout: PassageLayout,
                      element_size: float, n_line: int, with_map: bool) -> PassageRecord:
    """Receiver histories of every scenario of ``forces`` (see the module docstring)."""
    if abs(greens.dt - (forces.t[1] - forces.t[0])) > 1e-9 * greens.dt:
        raise ConfigError(
            f"config key 'simulation.output_interval' = {forces.t[1] - forces.t[0]:g} s differs "
            f"from the Green's functions' sample interval {greens.dt:g} s: allowed {greens.dt:g}"
        )
    h = float(greens.element_size)
    if abs(h - element_size) > 1e-9 * h:
        raise ConfigError(
            f"the Green's functions are of elements {h:g} m long along x, the soil model's "
            f"{element_size:g} m: allowed the Green's functions of this model (clear the cache)"
        )
    n = int(greens.order)
    d = greens.plane_offsets
    # receivers on element-boundary planes (every N-th node plane)
    k_sec = n * int(round(layout.x_section / h))
    k_map = k_sec + n * np.rint(layout.map_x / h).astype(int)
    lo = min(k_sec, int(k_map.min(initial=k_sec))) - int(d.max())
    hi = max(k_sec, int(k_map.max(initial=k_sec))) - int(d.min())
    planes = np.arange(max(lo, 0), hi + 1)
    pf = plane_forces(forces, h, planes, n)
    line = receiver_histories(greens, pf, np.array([k_sec - planes[0]]))
    line = {q: v[:, 0] for q, v in line.items()}
    mp = None
    if with_map and layout.map_x.size:
        m = receiver_histories(greens, pf, k_map - planes[0], receivers=np.arange(n_line),
                               quantities=("velocity", "acceleration"), components=(2,))
        mp = {q: v[:, :, :, 0] for q, v in m.items()}
    return PassageRecord(
        t=np.asarray(forces.t, float), receiver_y=greens.receiver_y,
        receiver_z=greens.receiver_z, line=line, map_x=layout.map_x, map=mp, layout=layout,
        forces=forces,
    )
