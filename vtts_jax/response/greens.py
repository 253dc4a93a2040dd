"""Green's functions of one soil model: the response to one sample of a fastener-force series.

The soil--tunnel model is linear, time invariant and uniform along x, and the track forces reach
it one way (as in the paper), so one FE run per geometry and soil serves every train, speed,
track class and irregularity seed (docs/response.md).

**Which impulse.** The track model gives fastener forces sampled every ``T`` (its
``output_interval``); a direct FE run applies them interpolated linearly in time
(:class:`~vtts_jax.soil.sources.loads.NodalSeries`), i.e. as ``f(t) = sum_j F_j hat((t - j T) / T)``
with the hat function ``max(0, 1 - |s|)``. The Green's run therefore applies one such hat, a
unit force (1 N upward on each rail, at the mid cross-section ``x_c``) rising from 0 at t = 0
to 1 at t = T and back to 0 at 2T, with a soil step ``dt = T / p`` (p whole: ``dt_divides``).
Every shifted hat then starts on a step, and because the explicit scheme is itself a linear
time-invariant recursion, ``u(k T) = sum_j F_j G_{k-j}`` reproduces the direct run to rounding
(tests/response/test_response_superposition.py): no deconvolution, no band limit other than the
track model's own sampling. ``G_k`` is the Green's run's record at ``(k + 1) T`` (lag k T after
the hat's peak; the record at t = 0 is exactly zero).

**Which record.** Each record at ``t_k = k T`` is the mean of the p soil steps in
``(t_k - T, t_k]`` (``record_mean``), not the sample at ``t_k``: next to the loaded rails (the
invert) the model's response above the record's Nyquist frequency 1 / (2 T) carries ~200 times
the energy of 1--80 Hz (quickstart, acceleration), and plain samples alias it into the band
(2 dB there with the single-rate step, 7 dB with local time stepping, whose fine-level
response up there differs). The box mean's zeros sit at the multiples of 1 / T, the frequencies
that alias to the lowest ones; it costs a delay of ~T / 2 and sinc(f T) in the band (-0.09 dB at
80 Hz for T = 1 ms). The direct run records the same way, so the superposition stays exact.

**Where.** The load goes where :func:`~vtts_jax.soil.sources.train_loads.fastener_loads` puts a
support at ``x_c``: on the ``track`` node set at ``y_c +- rail_half_gauge`` (both rails in a
full model; the one rail at y > 0 in a half model, whose symmetry plane supplies the other). The
receivers are every element-boundary node plane inside the unabsorbed region (offsets ``dx``
from ``x_c``) times a list of (y, z) points (default: the surface from the tunnel axis every 2 m
to the unabsorbed edge; the response is symmetric in y for the symmetric rail pair). A fastener
inside an element loads the element's node planes with the element's shape functions along x
(hex8: linear, two planes; order N: the GLL Lagrange polynomials, N + 1 planes), so it is the
weighted sum of unit loads on those planes.

**Order N: one run per plane class.** The model is invariant under shifts by whole elements
only, and an order-N element has N node planes per element length (``x_nodes[e N + j]``, class
j = 0..N-1, at the GLL points of the element) that are not shifts of one another. The Green's
functions are therefore N runs on one set-up: class j loads plane ``ic + j`` (``ic`` the
element-boundary plane nearest the middle of the unabsorbed region) and records at the same
element-boundary planes ``ic + N d``. Each (class, d) pair is one entry of the offset axis, with
its offset in node planes (``plane_offset = N d - j``) and in metres (``dx``), so the
superposition (:mod:`.superpose`) is the same sum over offsets for every order and exact against
a direct moving-load run to rounding (tests/response/test_response_sem.py). Hex8 is the case
N = 1 (one class, ``plane_offset = d``). The cost is N FE runs of the Green's record length,
one set-up. :func:`cached_greens` keeps each finished class run but the last in the cache
folder until the whole file is saved, so an interrupted computation resumes after them.

**Mirror images.** The GLL points are symmetric in the element, so class N - j's load sits as
far before an element boundary as class j's after one. A model that is its own mirror image in
x (the section extruded on symmetric node planes, absorbing layers at both ends) therefore
gives, for a load on plane ``L' = 2 i_m - ic - j`` (``i_m`` its middle plane; ``L'`` is of
class N - j), exactly class j's response reflected: the receivers at offsets ``-plane_offset``
see class j's record with u_x negated. Those are the class N - j entries, so only the classes
j <= N / 2 are run: ``floor(N / 2) + 1`` runs instead of N (order 3: 2, order 4: 3). The
mirrored load sits j planes from the middle where the run's class N - j would sit N - j
planes from it; the two differ only by what the far absorbing layers return, which the
superposition, built on shifts of one load, neglects in either case.

**How long.** Until the mechanical energy left in the model (kinetic + strain, checked after
every chunk) is below ``energy_tolerance`` of its maximum, capped at ``max_record`` [s]; the
length used and the ratio reached are reported.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.io import write_npz
from vtts_jax.soil.sources import STANDARD_HALF_GAUGE

#: Bumped whenever what a Green's file holds or how it is computed changes (old caches miss).
SCHEMA_VERSION = 6

ARRAYS = ("displacement", "velocity", "acceleration")


@dataclass
class Greens:
    """Green's functions of one model (numpy, SI).

    Attributes:
        t: (n_t,) lag after the unit sample's peak [s], ``t_k = k dt``.
        dx: (n_dx,) receiver x minus load x [m] of each offset (hex8: whole multiples of the
            element size; order N: N classes of load plane times the receiver planes).
        receiver_y, receiver_z: (n_r,) the receivers' y, z in the cross-section [m].
        displacement: G, (n_dx, n_r, 3, n_t) [m/N]: components x, y, z of the response to a
            unit upward force (1 N on each rail) sampled as one hat of width 2 dt.
        velocity: the same [m/s/N]; acceleration: the same [m/s^2/N].
        dt: sample interval [s] (= the track model's output interval).
        dt_soil: the FE step [s] (dt / dt_soil is whole).
        load_point: (n_rails, 3) [m] the points of the unit forces.
        key: hash of everything that determines the functions (cache key).
        info: mesh and material summary, record length, energy ratio reached, timings.
        plane_offset: (n_dx,) receiver node plane minus load node plane of each offset
            (integers; None: ``dx`` in whole elements, the hex8 files' layout).
        element_size: the element length along x [m] (None: from ``dx``).
        order: the element order N along x (1: hex8).
    """

    t: np.ndarray
    dx: np.ndarray
    receiver_y: np.ndarray
    receiver_z: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dt: float
    dt_soil: float
    load_point: np.ndarray
    key: str
    info: dict[str, Any] = field(default_factory=dict)
    plane_offset: np.ndarray | None = None
    element_size: float | None = None
    order: int = 1

    def __post_init__(self):
        if self.element_size is None:
            self.element_size = float(self.dx[1] - self.dx[0]) if self.dx.size > 1 else 1.0
        if self.plane_offset is None:
            self.plane_offset = np.rint(self.dx / self.element_size).astype(int)
        self.plane_offset = np.asarray(self.plane_offset, int)

    @property
    def plane_offsets(self) -> np.ndarray:
        """(n_dx,) receiver node plane minus load node plane of each offset (integers)."""
        return self.plane_offset

    @property
    def reach(self) -> float:
        """Largest |dx| [m]: forces farther than this from a receiver are left out."""
        return float(np.abs(self.dx).max())


@dataclass(frozen=True)
class GreensSetup:
    """What a Green's run needs besides the mesh and materials (all part of the cache key).

    ``solver`` holds the :class:`~vtts_jax.soil.solver.simulate.SoilSolver` keywords of the run's
    ``[solver]`` and ``[time]`` tables (cfl, formulation, Rayleigh frequencies, ...).
    """

    sample_interval: float  # T [s]
    receiver_y: tuple[float, ...]
    receiver_z: tuple[float, ...]
    absorbing: Any  # AbsorbingSpec
    solver: dict[str, Any]
    energy_tolerance: float  # [response] energy_tolerance
    max_record: float  # [s] [response] max_record
    dtype: str = "float32"
    rail_half_gauge: float = STANDARD_HALF_GAUGE  # [m]
    track_set: str = "track"
    chunk_steps: int = 200


def _array_digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def greens_key(mesh, materials: dict[str, dict[str, float]], setup: GreensSetup) -> str:
    """sha256 of the mesh arrays, the materials and every setting of ``setup``."""
    desc = {
        "schema": SCHEMA_VERSION,
        "mesh": _array_digest(
            np.asarray(mesh.section_nodes, np.float64), np.asarray(mesh.section_quads, np.int64),
            np.asarray(mesh.section_material, np.int64), np.asarray(mesh.x_nodes, np.float64),
        ),
        "symmetric_y0": bool(mesh.symmetric_y0),
        "order": element_order(mesh),
        "track_nodes": _array_digest(np.asarray(mesh.node_sets.get(setup.track_set, []))),
        "materials": {k: {p: float(v) for p, v in d.items()} for k, d in materials.items()},
        "setup": asdict(setup),
    }
    text = json.dumps(desc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def unabsorbed_x_planes(mesh, absorbing_thickness: float) -> np.ndarray:
    """Indices of the node planes at least ``absorbing_thickness`` from both x ends."""
    x = mesh.x_nodes
    eps = 1e-9 * max(1.0, float(x[-1] - x[0]))
    inside = (x >= x[0] + absorbing_thickness - eps) & (x <= x[-1] - absorbing_thickness + eps)
    return np.flatnonzero(inside)


def element_order(mesh) -> int:
    """The element order along x: N of an order-N mesh, 1 for hex8."""
    return int(getattr(mesh, "order", 1))


def element_boundary_planes(mesh, absorbing_thickness: float) -> np.ndarray:
    """Indices of the element-boundary node planes (every N-th plane of an order-N mesh) at
    least ``absorbing_thickness`` from both x ends."""
    planes = unabsorbed_x_planes(mesh, absorbing_thickness)
    return planes[planes % element_order(mesh) == 0]


def greens_planes(mesh, absorbing_thickness: float) -> tuple[int, np.ndarray]:
    """(load plane, receiver planes): :func:`element_boundary_planes` and the one of them
    nearest their middle, where the Green's runs put their loads (class j at ``load + j``)."""
    planes = element_boundary_planes(mesh, absorbing_thickness)
    if planes.size < 3:
        raise ConfigError(
            f"config key 'domain.length_x' gives {mesh.x_nodes.size} node planes, of which "
            f"{planes.size} element-boundary planes lie outside the absorbing layers: allowed a "
            "model with at least 3"
        )
    return int(planes[planes.size // 2]), planes


def _part_path(parts_dir: Path, key: str, j: int) -> Path:
    return parts_dir / f"greens-{key[:20]}.class{j}.npz"


def _save_part(parts_dir: Path | None, key: str, j: int, res, history=None) -> None:
    """One finished plane-class run of an order-N set-up, kept so that an interrupted
    computation resumes after it (atomic write; deleted once the whole file is saved)."""
    if parts_dir is None:
        return
    arrays = {name: np.asarray(getattr(res, name)) for name in ARRAYS}
    write_npz(_part_path(parts_dir, key, j), key=key, steps_done=int(res.steps_done),
              wall_time=float(res.wall_time), compile_time=float(res.compile_time),
              history=np.asarray(history if history is not None else np.zeros((0, 2))),
              **arrays)


def _load_part(parts_dir: Path | None, key: str, j: int, log=print):
    """The saved run of class ``j`` (a namespace with the run's arrays, steps_done, wall_time,
    compile_time, history) or None: none saved, or unreadable or of another key (ignored)."""
    from types import SimpleNamespace

    if parts_dir is None:
        return None
    path = _part_path(parts_dir, key, j)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 - a part that cannot be read is recomputed
        return None
    if str(d.get("key")) != key or not set(ARRAYS) <= set(d):
        return None
    log(f"Green's functions: plane class {j} reused from {path}")
    return SimpleNamespace(steps_done=int(d["steps_done"]), wall_time=float(d["wall_time"]),
                           compile_time=float(d["compile_time"]), history=d["history"],
                           **{name: d[name] for name in ARRAYS})


def remove_parts(parts_dir: str | Path, key: str) -> None:
    """Delete the per-class parts of ``key`` (after the whole file was saved)."""
    for f in Path(parts_dir).expanduser().glob(f"greens-{key[:20]}.class*.npz"):
        f.unlink(missing_ok=True)


def x_mirror_symmetric(mesh, setup: GreensSetup) -> bool:
    """Whether the model is its own mirror image about its middle x plane: node planes placed
    symmetrically (the section is the same along x) and absorbing layers, not a symmetry plane,
    at both x ends."""
    x = np.asarray(mesh.x_nodes, float)
    tol = 1e-9 * max(1.0, float(x[-1] - x[0]))
    return (not setup.solver.get("symmetry_x0", False)
            and bool(np.all(np.abs(x + x[::-1] - (x[0] + x[-1])) <= tol)))


def compute_greens(
    mesh, materials_table, materials: dict[str, dict[str, float]], setup: GreensSetup,
    *, progress: bool = True, log=print, parts_dir: str | Path | None = None,
    mirror: bool = True,
) -> Greens:
    """Run the Green's-function FE model (see the module docstring).

    ``parts_dir``: where an order-N set-up keeps each finished plane-class run but the last
    (``greens-<key>.class<j>.npz``), and where it looks for them first: a computation
    interrupted after some classes resumes after them (the set-up is redone; the runs are the
    same, the record length is class 0's). ``info["resumed_classes"]`` lists the classes read,
    ``info["resumed_run_s"]`` their run time, which ``info["wall_s"]`` includes.

    ``mirror``: on a model that is its own mirror image in x (:func:`x_mirror_symmetric`), run
    only the classes j <= N / 2 and take class N - j as class j reflected (``info
    ["mirrored_classes"]``); False runs every class.
    """
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.train_loads import fastener_loads

    key = greens_key(mesh, materials, setup)
    T = float(setup.sample_interval)
    n_class = element_order(mesh)
    ic, planes = greens_planes(mesh, setup.absorbing.thickness if setup.absorbing.enabled
                               else 0.0)
    x_c = float(mesh.x_nodes[ic])
    dx = mesh.x_nodes[planes] - x_c
    ry = np.asarray(setup.receiver_y, float)
    rz = np.asarray(setup.receiver_z, float)
    pts = np.array([[x_c + d, y, z] for d in dx for y, z in zip(ry, rz, strict=True)])
    names = [f"dx{d:+g}_y{y:g}_z{z:g}" for d in dx for y, z in zip(ry, rz, strict=True)]
    keys = [f"response receiver (y = {y:g}, z = {z:g}) at dx = {d:g}"
            for d in dx for y, z in zip(ry, rz, strict=True)]
    # one support on plane ic + j whose fastener force is -1 N (soil force +1 N up) for one
    # sample: class j's unit load
    t_series = T * np.arange(4)

    def unit_load(j: int):
        return fastener_loads(
            mesh, t_series, np.array([[0.0, -1.0, 0.0, 0.0]]),
            np.array([float(mesh.x_nodes[ic + j])]), rail_half_gauge=setup.rail_half_gauge,
            track_set=setup.track_set, key="response",
        )

    unit = unit_load(0)
    float64 = setup.dtype == "float64"
    t0 = time.perf_counter()
    with jax.enable_x64(float64):
        solver = SoilSolver(
            mesh, materials_table, loads=unit.load, receivers=pts, receiver_keys=keys,
            receiver_names=names, dt="auto", dt_divides=T, record_every=None, record_mean=True,
            absorbing=setup.absorbing, dtype=jnp.float64 if float64 else jnp.float32,
            chunk_steps=setup.chunk_steps, **setup.solver,
        )
        p = solver.record_every
        setup_s = time.perf_counter() - t0
        n_max = int(np.ceil(setup.max_record / solver.dt)) + 2 * p
        history: list[tuple[float, float]] = []

        def stop(state, done: int) -> bool:
            e = solver.energy(state)
            history.append((done * solver.dt, e))
            e_max = max(h[1] for h in history)
            # the hat is over after 2 T; before that the energy is still being put in
            return done * solver.dt > 3 * T and e <= setup.energy_tolerance * e_max

        parts = None if parts_dir is None or n_class == 1 else Path(parts_dir).expanduser()
        # classes past N / 2 are the mirror images of classes below it (x_mirror_symmetric)
        mirrored = mirror and n_class > 2 and x_mirror_symmetric(mesh, setup)
        n_run = n_class // 2 + 1 if mirrored else n_class
        resumed = []
        res = _load_part(parts, key, 0, log)
        if res is None:
            res = solver.run(n_max, progress=progress, stop_when=stop)
            if n_run > 1:
                _save_part(parts, key, 0, res, history)
        else:
            resumed.append(0)
            history.extend(map(tuple, res.history))
        # the other classes for the same number of steps (one record length for all)
        runs = [res]
        for j in range(1, n_run):
            r = _load_part(parts, key, j, log)
            if r is None:
                r = solver.run(int(res.steps_done), progress=progress, loads=unit_load(j).load)
                if j < n_run - 1:
                    _save_part(parts, key, j, r)
            else:
                resumed.append(j)
            runs.append(r)
    # a resumed computation counts the run time of the classes it read (their set-up is lost)
    resumed_run_s = float(sum(runs[j].wall_time for j in resumed))
    wall = time.perf_counter() - t0 + resumed_run_s
    n_rec = res.displacement.shape[1]
    shape = (dx.size, ry.size, n_rec, 3)
    # class j's offsets: receiver plane ic + N d minus load plane ic + j
    x_load = mesh.x_nodes[ic + np.arange(n_run)]
    offsets = [planes - (ic + j) for j in range(n_run)]
    dxs = [mesh.x_nodes[planes] - xl for xl in x_load]
    arrays = {name: [np.transpose(getattr(r, name).reshape(shape), (0, 1, 3, 2))[..., 1:]
                     for r in runs] for name in ARRAYS}
    mirror_of = list(range(n_class - n_run, 0, -1)) if mirrored else []
    for j in mirror_of:
        # class N - j is class j reflected in x: offsets and u_x change sign
        offsets.append(-offsets[j][::-1])
        dxs.append(-dxs[j][::-1])
        for name in ARRAYS:
            a = arrays[name][j][::-1].copy()
            a[:, :, 0] *= -1.0
            arrays[name].append(a)
    arrays = {name: np.ascontiguousarray(np.concatenate(a)) for name, a in arrays.items()}
    dx_all = np.concatenate(dxs)
    plane_offset = np.concatenate(offsets)
    energies = np.array(history)
    e_ratio = float(energies[-1, 1] / energies[:, 1].max()) if energies.size else float("nan")
    info = {
        "x_load": x_c,
        "record_length_s": float((n_rec - 1) * T),
        "energy_ratio_at_end": e_ratio,
        "energy_tolerance": setup.energy_tolerance,
        "stopped_by": "energy" if e_ratio <= setup.energy_tolerance else "max_record",
        "steps": int(res.steps_done),
        "load_plane_classes": n_class,
        "class_runs": n_run,
        # the classes N - j taken as class j's mirror images, by their order in the arrays
        "mirrored_classes": [n_class - j for j in mirror_of],
        "steps_per_sample": p,
        "dt_stable": float(solver.dt_stable),
        "dt": float(solver.dt),
        "time_stepping": solver.time_stepping_info(),
        "setup_s": setup_s,
        "compile_s": float(res.compile_time),
        "run_s": float(sum(r.wall_time for r in runs)),
        "wall_s": wall,
        "resumed_classes": resumed,
        "resumed_run_s": resumed_run_s,
        "n_elements": int(mesh.n_elements),
        "n_receivers": int(pts.shape[0]),
        "half_model": bool(mesh.symmetric_y0),
        "materials": materials,
        "absorbing_kind": setup.absorbing.kind if setup.absorbing.enabled else "none",
        "damping": "constant_q" if solver.arrays.attenuation is not None else "rayleigh",
        "dtype": setup.dtype,
    }
    if solver.arrays.attenuation is None:
        # per material, the fraction of its elements whose Rayleigh beta K the policy kept
        info["beta_applied_fraction_of_elements"] = dict(solver.stiffness_damping_fraction)
    if energies.size:
        info["energy_history"] = {"t": energies[:, 0], "ratio": energies[:, 1]
                                  / energies[:, 1].max()}
    log(
        f"Green's functions: {res.steps_done} steps of {solver.dt:.4g} s "
        f"({info['record_length_s']:.3f} s recorded, energy left {e_ratio:.2e} of its peak, "
        f"stopped by {info['stopped_by']}; "
        f"{dict(constant_q='constant-Q', rayleigh='Rayleigh')[info['damping']]} damping)"
        + (f", {n_run} runs for the {n_class} node-plane classes of the order-{n_class} "
           "elements" + (f" ({n_class - n_run} the mirror images of others)" if mirrored else "")
           if n_class > 1 else "") + f" in {wall:.1f} s"
    )
    return Greens(
        t=T * np.arange(n_rec - 1), dx=dx_all, receiver_y=ry, receiver_z=rz,
        dt=T, dt_soil=float(solver.dt), load_point=np.asarray(unit.points), key=key, info=info,
        plane_offset=plane_offset, element_size=float(mesh.dx), order=n_class, **arrays,
    )


def save_greens(path: str | Path, g: Greens) -> Path:
    """Write ``greens.npz`` atomically (arrays + ``key`` + ``array_sha256`` + info as JSON)."""
    digest = _array_digest(*(getattr(g, a) for a in ARRAYS))
    return write_npz(
        path, t=g.t, dx=g.dx, receiver_y=g.receiver_y, receiver_z=g.receiver_z,
        G=g.displacement, G_velocity=g.velocity, G_acceleration=g.acceleration, dt=g.dt,
        dt_soil=g.dt_soil, load_point=g.load_point, key=g.key, array_sha256=digest,
        schema=SCHEMA_VERSION, info=json.dumps(_plain(g.info)), plane_offset=g.plane_offset,
        element_size=g.element_size, order=g.order,
        axes="G[offset (dx, plane_offset), receiver, component (x, y, z), t]; unit: per N of "
             "upward force on each rail",
    )


def load_greens(path: str | Path, expected_key: str | None = None) -> Greens:
    """Read a ``greens.npz``; refuse a file whose arrays or key do not match (ConfigError)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same user error
        raise ConfigError(f"Green's-function file {str(path)!r} cannot be read: {exc}") from exc
    need = {"t", "dx", "receiver_y", "receiver_z", "G", "G_velocity", "G_acceleration", "dt",
            "key", "array_sha256"}
    if not need <= set(d):
        raise ConfigError(
            f"Green's-function file {str(path)!r} lacks {sorted(need - set(d))}: delete it or "
            "set [response] cache_dir elsewhere"
        )
    digest = _array_digest(d["G"], d["G_velocity"], d["G_acceleration"])
    key = str(d["key"])
    if digest != str(d["array_sha256"]) or (expected_key is not None and key != expected_key):
        raise ConfigError(
            f"Green's-function cache file {str(path)!r} does not match its hash (stored key "
            f"{key[:12]}..., expected {str(expected_key)[:12]}...; array digest "
            f"{'ok' if digest == str(d['array_sha256']) else 'differs'}): delete the file to "
            "recompute it"
        )
    info = json.loads(str(d["info"])) if "info" in d else {}
    return Greens(
        t=d["t"], dx=d["dx"], receiver_y=d["receiver_y"], receiver_z=d["receiver_z"],
        displacement=d["G"], velocity=d["G_velocity"], acceleration=d["G_acceleration"],
        dt=float(d["dt"]), dt_soil=float(d.get("dt_soil", np.nan)),
        load_point=d.get("load_point", np.zeros((0, 3))), key=key, info=info,
        plane_offset=d.get("plane_offset"),
        element_size=float(d["element_size"]) if "element_size" in d else None,
        order=int(d.get("order", 1)),
    )


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def cached_greens(
    mesh, materials_table, materials: dict[str, dict[str, float]], setup: GreensSetup,
    cache_dir: str | Path, *, progress: bool = True, log=print,
) -> tuple[Greens, Path, bool]:
    """The Green's functions from ``cache_dir`` if a file with their key is there, else computed
    and stored there. Returns (greens, path, reused)."""
    key = greens_key(mesh, materials, setup)
    path = Path(cache_dir).expanduser() / f"greens-{key[:20]}.npz"
    if path.is_file():
        g = load_greens(path, key)
        log(f"Green's functions reused from {path}")
        return g, path, True
    g = compute_greens(mesh, materials_table, materials, setup, progress=progress, log=log,
                       parts_dir=path.parent)
    save_greens(path, g)
    remove_parts(path.parent, key)
    return g, path, False
