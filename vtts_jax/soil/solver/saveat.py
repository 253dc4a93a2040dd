"""What a soil run records: :class:`SaveAt` (the receivers, every how many steps, box means,
snapshots of a node set)."""

from __future__ import annotations

import equinox as eqx
import jax

from vtts_jax.soil.mesh.receivers import PointWeights


class SaveAt(eqx.Module):
    """What a run records.

    Attributes:
        points: the receivers (a :class:`~vtts_jax.soil.mesh.receivers.PointWeights`), or None.
        every: record every this many steps (t = k every dt); the steps in between are built
            without receivers and cost nothing extra.
        mean: with every = k > 1, each record is the mean of the k step samples in
            (t - k dt, t] (:func:`~vtts_jax.soil.solver.explicit.trailing_means`).
        snapshot_nodes: section node indices whose u (all x) is recorded every
            ``snapshot_every`` steps, or None.
        snapshot_every: 0: no snapshots.
    """

    points: PointWeights | None = None
    every: int = eqx.field(static=True, default=1)
    mean: bool = eqx.field(static=True, default=False)
    snapshot_nodes: jax.Array | None = None
    snapshot_every: int = eqx.field(static=True, default=0)

    def __check_init__(self):
        if int(self.every) < 1:
            raise ValueError(f"SaveAt.every must be >= 1, got {self.every!r}")
        if self.snapshot_every and self.snapshot_nodes is None:
            raise ValueError("SaveAt.snapshot_every needs snapshot_nodes")

    @property
    def group(self) -> int:
        """Steps per record group: a chunk's length is a multiple of it."""
        return max(int(self.every), int(self.snapshot_every) or 1)


def as_saveat(saveat: SaveAt | PointWeights | None) -> SaveAt:
    """A :class:`SaveAt` for a PointWeights (every step) or None (nothing recorded)."""
    return saveat if isinstance(saveat, SaveAt) else SaveAt(saveat)
