"""External loads of the soil model as pure functions of time, evaluated inside the scan.

Every load turns a time ``t`` [s] into consistent nodal forces: the flat indices ``c * n2 * nxn +
j * nxn + ix`` into the canonical field (3, n2, nxn) and the force values [N] there. A point force
``F e_c`` at a point p inside element e gives ``f_a = N_a(p) F`` at the element's 8 nodes (the
consistent load vector of a Dirac force: ``f_a = int N_a F delta(x - p) dV``). Because the hex8
shape functions reproduce constants and linear functions, ``sum_a f_a = F`` and
``sum_a x_a f_a = p F``: the force and its moment are exact (tests check both).

Load kinds:

* :class:`PointLoad` -- fixed point, any time function (Ricker, smoothed step, sampled series).
* :class:`MovingLoad` -- the paper's VDLOAD: a point force moving along x, x(t) = x0 + v t at fixed
  (y, z), with a time-varying amplitude; zero while the point is outside the model.
* :class:`NodalSeries` -- many point loads at once with sampled histories (the fastener forces of
  a train: ``n_supports x n_t`` at given points), linearly interpolated in time.

Vertical forces are positive up (+z), as all of the project's vectors; a downward wheel load is a
negative ``amplitude``.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.mesh.receivers import locate_points, section_weights
from vtts_jax.soil.mesh.types import ExtrudedMesh

COMPONENTS = ("x", "y", "z")


# -- time functions -----------------------------------------------------------------------------
class TimeFunction(eqx.Module):
    """A scalar force history f(t) [N]; subclasses implement ``__call__``."""

    @abc.abstractmethod
    def __call__(self, t: jnp.ndarray) -> jnp.ndarray:
        """f(t) [N] at times ``t`` [s]."""


class Ricker(TimeFunction):
    """Ricker wavelet ``A (1 - 2 a) exp(-a)``, ``a = (pi f0 (t - t0))^2``.

    ``f0`` [Hz] is the peak frequency of its spectrum (energy mostly below ~2.5 f0), ``t0`` [s]
    the centre (default ``1.5 / f0`` so it starts from rest: f(0)/A = -1e-8).
    """

    amplitude: jnp.ndarray
    f0: jnp.ndarray
    t0: jnp.ndarray

    def __init__(self, amplitude: float, f0: float, t0: float | None = None):
        self.amplitude = jnp.asarray(amplitude, dtype=float)
        self.f0 = jnp.asarray(f0, dtype=float)
        self.t0 = jnp.asarray(1.5 / f0 if t0 is None else t0, dtype=float)

    def __call__(self, t):
        a = (jnp.pi * self.f0 * (t - self.t0)) ** 2
        return self.amplitude * (1.0 - 2.0 * a) * jnp.exp(-a)


class SmoothedStep(TimeFunction):
    """Step of height A starting at ``t0`` [s] with a half-cosine rise of ``rise_time`` [s]."""

    amplitude: jnp.ndarray
    rise_time: jnp.ndarray
    t0: jnp.ndarray

    def __init__(self, amplitude: float, rise_time: float, t0: float = 0.0):
        self.amplitude = jnp.asarray(amplitude, dtype=float)
        self.rise_time = jnp.asarray(rise_time, dtype=float)
        self.t0 = jnp.asarray(t0, dtype=float)

    def __call__(self, t):
        s = jnp.clip((t - self.t0) / self.rise_time, 0.0, 1.0)
        return self.amplitude * 0.5 * (1.0 - jnp.cos(jnp.pi * s))


class Sampled(TimeFunction):
    """A sampled series, linearly interpolated; zero before the first and after the last sample.

    ``times`` [s] increasing, ``values`` [N], ``scale`` a factor applied to the values.
    """

    times: jnp.ndarray
    values: jnp.ndarray
    scale: jnp.ndarray

    def __init__(self, times: Sequence[float], values: Sequence[float], scale: float = 1.0):
        self.times = jnp.asarray(times, dtype=float)
        self.values = jnp.asarray(values, dtype=float)
        self.scale = jnp.asarray(scale, dtype=float)

    def __call__(self, t):
        return self.scale * jnp.interp(t, self.times, self.values, left=0.0, right=0.0)


# -- loads ---------------------------------------------------------------------------------------
class Load(eqx.Module):
    """Base class: ``nodal(t) -> (flat_index (K,), force (K,))`` in the canonical field."""

    @abc.abstractmethod
    def nodal(self, t: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        """(flat indices (K,), nodal forces (K,) [N]) into the canonical field at time ``t``."""

    @abc.abstractmethod
    def amplitude(self, t: jnp.ndarray) -> jnp.ndarray:
        """The applied force [N] (for a set of loads: their sum)."""

    @abc.abstractmethod
    def position(self, t: jnp.ndarray) -> jnp.ndarray:
        """Point of application (3,) [m] (for a set of loads: the first)."""


class PointLoad(Load):
    """A point force ``f(t) e_component`` at a fixed point."""

    nodes: jnp.ndarray  # (8,) flat node index j * nxn + ix
    weights: jnp.ndarray  # (8,)
    time_function: TimeFunction
    point: np.ndarray  # (3,) [m]: a leaf, so a load elsewhere runs the same compiled program
    component: int = eqx.field(static=True)
    n_field: int = eqx.field(static=True)  # n2 * nxn

    def __init__(self, mesh: ExtrudedMesh, point, component, time_function, key="loads.point"):
        pw = locate_points(mesh, np.asarray(point, float)[None, :], [key])
        self.nodes = pw.nodes[0]
        self.weights = pw.weights[0]
        self.time_function = time_function
        self.point = np.asarray(point, dtype=float).reshape(3)
        self.component = _component(component)
        self.n_field = mesh.n_nodes

    def nodal(self, t):
        idx = self.component * self.n_field + self.nodes
        return idx, self.weights * self.time_function(t)

    def amplitude(self, t):
        return self.time_function(t)

    def position(self, t):
        return jnp.asarray(self.point)


class MovingLoad(Load):
    """A point force moving along x: x(t) = x0 + speed t at fixed (y, z), amplitude f(t).

    Outside ``[x_min, x_max]`` of the mesh the load is off (zero): a load that enters the model
    through its end face appears there, as the paper's VDLOAD applied on the model only.
    """

    x0: jnp.ndarray
    speed: jnp.ndarray
    section_nodes: jnp.ndarray  # (4,)
    section_weights: jnp.ndarray  # (4,)
    time_function: TimeFunction
    y: float = eqx.field(static=True)
    z: float = eqx.field(static=True)
    component: int = eqx.field(static=True)
    mesh_x0: float = eqx.field(static=True)
    mesh_x1: float = eqx.field(static=True)
    dx: float = eqx.field(static=True)
    n_x_nodes: int = eqx.field(static=True)
    n_field: int = eqx.field(static=True)

    def __init__(
        self, mesh: ExtrudedMesh, x0, y, z, speed, component, time_function, key="loads.moving"
    ):
        nodes, weights = section_weights(mesh, float(y), float(z), key)
        self.x0 = jnp.asarray(x0, dtype=float)
        self.speed = jnp.asarray(speed, dtype=float)
        self.section_nodes = jnp.asarray(nodes, dtype=jnp.int32)
        self.section_weights = jnp.asarray(weights)
        self.time_function = time_function
        self.y, self.z = float(y), float(z)
        self.component = _component(component)
        self.mesh_x0 = float(mesh.x_nodes[0])
        self.mesh_x1 = float(mesh.x_nodes[-1])
        self.dx = mesh.dx
        self.n_x_nodes = mesh.n_x_nodes
        self.n_field = mesh.n_nodes

    def x_of_t(self, t):
        return self.x0 + self.speed * t

    def nodal(self, t):
        x = self.x_of_t(t)
        s = (x - self.mesh_x0) / self.dx
        ix = jnp.clip(jnp.floor(s), 0, self.n_x_nodes - 2).astype(jnp.int32)
        xi = jnp.clip(s - ix, 0.0, 1.0)
        inside = (x >= self.mesh_x0) & (x <= self.mesh_x1)
        f = jnp.where(inside, self.time_function(t), 0.0)
        base = self.component * self.n_field + self.section_nodes * self.n_x_nodes + ix
        idx = jnp.concatenate([base, base + 1])
        vals = jnp.concatenate([self.section_weights * (1.0 - xi), self.section_weights * xi])
        return idx, vals * f

    def amplitude(self, t):
        x = self.x_of_t(t)
        inside = (x >= self.mesh_x0) & (x <= self.mesh_x1)
        return jnp.where(inside, self.time_function(t), 0.0)

    def position(self, t):
        return jnp.stack([self.x_of_t(t), jnp.asarray(self.y), jnp.asarray(self.z)])


class NodalSeries(Load):
    """Many point forces at once with sampled histories (e.g. a train's fastener forces).

    ``points`` (S, 3) [m]; ``forces`` (S, n_t) [N] sampled at ``t_start + k * dt_series``,
    linearly interpolated in time and zero outside the sampled interval.
    """

    nodes: jnp.ndarray  # (S, 8)
    weights: jnp.ndarray  # (S, 8)
    forces: jnp.ndarray  # (S, n_t)
    points: np.ndarray  # (S, 3) [m], numpy leaf (output only)
    dt_series: float = eqx.field(static=True)
    t_start: float = eqx.field(static=True)
    component: int = eqx.field(static=True)
    n_field: int = eqx.field(static=True)

    def __init__(
        self, mesh, points, forces, dt_series, component="z", t_start=0.0, key="loads.series",
        *, locate=None,
    ):
        # locate(mesh, points, keys) -> PointWeights: the mesh's own element basis (hex8's
        # locate_points by default; the order-N mesh passes its node_points)
        pts = np.atleast_2d(np.asarray(points, float))
        pw = (locate or locate_points)(mesh, pts,
                                       [f"{key}.points[{i}]" for i in range(len(pts))])
        forces = jnp.asarray(forces)
        if forces.ndim != 2 or forces.shape[0] != len(pts):
            raise ValueError("forces must have shape (n_points, n_t)")
        self.nodes = pw.nodes
        self.weights = pw.weights
        self.forces = forces
        self.points = pts
        self.dt_series = float(dt_series)
        self.t_start = float(t_start)
        self.component = _component(component)
        self.n_field = mesh.n_nodes

    def force_at(self, t):
        """(S,) forces at time t [N]."""
        n_t = self.forces.shape[1]
        s = (t - self.t_start) / self.dt_series
        k0 = jnp.clip(jnp.floor(s), 0, n_t - 1).astype(jnp.int32)
        k1 = jnp.minimum(k0 + 1, n_t - 1)
        w = jnp.clip(s - k0, 0.0, 1.0)
        f = self.forces[:, k0] * (1.0 - w) + self.forces[:, k1] * w
        inside = (s >= 0.0) & (s <= n_t - 1)
        return jnp.where(inside, f, 0.0)

    def nodal(self, t):
        idx = self.component * self.n_field + self.nodes
        vals = self.weights * self.force_at(t)[:, None]
        return idx.reshape(-1), vals.reshape(-1)

    def amplitude(self, t):
        return jnp.sum(self.force_at(t))

    def position(self, t):
        return jnp.asarray(self.points[0])


class LoadSet(Load):
    """The sum of several loads (one scatter per step)."""

    loads: tuple[Load, ...]

    def __init__(self, loads: Sequence[Load]):
        self.loads = tuple(loads)

    def nodal(self, t):
        if not self.loads:
            return jnp.zeros((0,), jnp.int32), jnp.zeros((0,))
        parts = [ld.nodal(t) for ld in self.loads]
        return (
            jnp.concatenate([p[0].reshape(-1) for p in parts]),
            jnp.concatenate([p[1].reshape(-1) for p in parts]),
        )

    def amplitude(self, t):
        return sum((ld.amplitude(t) for ld in self.loads), jnp.zeros(()))

    def amplitudes(self, t):
        """(n_loads,) each load's force [N]."""
        return jnp.stack([ld.amplitude(t) for ld in self.loads])

    def positions(self, t):
        """(n_loads, 3) each load's point of application [m]."""
        return jnp.stack([ld.position(t) for ld in self.loads])

    def position(self, t):
        return self.loads[0].position(t)


def nodal_force_field(load: Load, t, field_shape, dtype=jnp.float32) -> jnp.ndarray:
    """The load's nodal forces at time ``t`` as a dense canonical field (for tests, plots)."""
    idx, vals = load.nodal(jnp.asarray(t))
    n = int(np.prod(field_shape))
    return jnp.zeros((n,), dtype).at[idx].add(vals.astype(dtype)).reshape(field_shape)


def _component(c) -> int:
    if isinstance(c, str):
        return COMPONENTS.index(c)
    c = int(c)
    if c not in (0, 1, 2):
        raise ValueError(f"component must be x, y, z or 0..2, got {c!r}")
    return c
