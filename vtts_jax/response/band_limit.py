"""The passage's band limit: every history high-passed before any metric (docs/response.md,
"A 1 Hz band limit")."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vtts_jax.response.passage import PassageRecord


def band_limit(rec: PassageRecord, highpass_hz: float) -> PassageRecord:
    """The record with every history high-passed at ``highpass_hz`` (zero phase), in place."""
    from vtts_jax.metrics import highpass

    dt = float(rec.t[1] - rec.t[0])
    if highpass_hz > 0:
        rec.line = {q: highpass(v, dt, highpass_hz).astype(v.dtype) for q, v in rec.line.items()}
        if rec.map is not None:
            rec.map = {q: highpass(v, dt, highpass_hz).astype(v.dtype)
                       for q, v in rec.map.items()}
    rec.info["highpass_hz"] = highpass_hz
    return rec
