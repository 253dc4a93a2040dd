"""The paper's own soil mesh on configs/paper/h*.toml, for the benchmarks that measure it.

The shipped depth configs run order-3 spectral elements at 3 m (their ``[mesh]`` comments give
why). The paper's mesh (Section 2.3) is hex8 at 1 m with the size rule dx < Cs / (6 fmax) at
fmax = 40 Hz; at H = 9 m that rule needs 0.8 m (the tunnel sits in the 8-12 m layer, Cs = 204.9
m/s). The benchmarks whose figures are of that model (its per-step cost, its stable step, the
local time stepping on it, the hex8 Section 4 study) load the depth configs through
:func:`load_config`, which puts it back, so that their results stay those of the model they name.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAPER_DIR = ROOT / "configs" / "paper"
PAPER_FMAX_HZ = 40.0  # [Hz] Section 2.3: the highest frequency of the AAR spectrum used


def paper_element_size(depth_m: float) -> float:
    """The hex8 element size [m] of the paper's mesh at tunnel depth ``depth_m`` [m]."""
    return 0.8 if float(depth_m) == 9.0 else 1.0


def as_paper_hex8(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg``, a loaded configs/paper/h*.toml, on the paper's hex8 mesh (changed in place and
    returned)."""
    depth = cfg["tunnel"]["centre_depth"]
    cfg["mesh"].update(order=1, element_size=paper_element_size(depth), fmax_hz=PAPER_FMAX_HZ)
    return cfg


def is_paper_depth_config(path: str | Path) -> bool:
    """Whether ``path`` is one of configs/paper/h*.toml."""
    p = Path(path).resolve()
    return p.parent == PAPER_DIR.resolve() and re.fullmatch(r"h\d+\.toml", p.name) is not None


def load_config(path: str | Path) -> dict[str, Any]:
    """The TOML at ``path`` (absolute, or relative to the working folder or else to the
    repository root), on the paper's hex8 mesh if it is one of the depth configs."""
    from vtts_jax.config import load_toml

    p = Path(path)
    if not p.is_absolute() and not p.exists():
        p = ROOT / p
    cfg = load_toml(p)
    return as_paper_hex8(cfg) if is_paper_depth_config(p) else cfg
