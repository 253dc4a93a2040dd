"""`vtts mesh` and `vtts soil` at order N on every shipped config with a soil geometry.

Each config under configs/ with a ``[domain]`` table is copied with ``[mesh] order = N``,
``element_size`` set to ``--element-size`` (``--halfspace-element-size`` for half-space boxes)
and ``mesh.fmax_hz`` lowered so that the size rule allows it (it sets only the rule), then

* ``vtts mesh`` writes it as .vtu; the file is read back with meshio and its Lagrange hexahedra
  counted against the mesh report's elements;
* ``vtts soil`` runs ``--duration`` seconds of it with the config's loads and receivers (its
  own time stepping, PML and stability check), where it is a `vtts soil` config (point or moving
  loads and receivers, no table of another command): the records must be finite.

The geometry is what is checked (sections, layers crossing the O-grid, the base, the half
model, the PML), not the resolution: the meshes are coarse.

    python benchmarks/sem_shipped_configs.py --order 3

Writes benchmarks/results/sem_shipped_configs.json (atomic) after every config.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.config import load_toml  # noqa: E402
from vtts_jax.io import write_json  # noqa: E402

#: tables of other commands: such a config is meshed but not run by `vtts soil`
OTHER_COMMANDS = ("scenario", "study", "calibration", "train", "simulation", "response")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def dump_toml(d: dict, prefix: tuple[str, ...] = ()) -> str:
    """TOML text of a loaded config (tables, arrays of tables, scalars, lists)."""
    def is_tables(v) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{_key(k)} = {_value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not is_tables(v)]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in d.items():
        path = ".".join(_key(p) for p in (*prefix, k))
        if isinstance(v, dict):
            out += f"\n[{path}]\n" + dump_toml(v, (*prefix, k))
        elif is_tables(v):
            for item in v:
                out += f"\n[[{path}]]\n" + dump_toml(item, (*prefix, k))
    return out


def order_n_config(cfg: dict, order: int, element_size: float) -> dict:
    cfg = json.loads(json.dumps(cfg))  # a deep copy
    cfg.setdefault("mesh", {}).update(order=order, element_size=element_size, fmax_hz=1.0)
    return cfg


def _vtts(command: str, cfg: dict, cfg_path: Path, out: Path) -> tuple[dict, str | None]:
    """Write ``cfg`` to ``cfg_path`` and run ``vtts <command> cfg_path --out out``: (the row's
    rc, wall and, on failure, the output's tail; the output's tail on success, else None)."""
    cfg_path.write_text(dump_toml(cfg))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "vtts_jax.cli", command, str(cfg_path), "--out",
                        str(out)], capture_output=True, text=True)
    tail = (p.stdout + p.stderr)[-2000:]
    row = {"rc": p.returncode, "wall_s": time.perf_counter() - t0}
    if p.returncode != 0:
        row["output"] = tail
        return row, None
    return row, tail


def check_config(path: Path, args, work: Path) -> dict:
    import meshio

    raw = load_toml(path)
    halfspace = raw.get("domain", {}).get("kind") == "halfspace"
    h = args.halfspace_element_size if halfspace else args.element_size
    cfg = order_n_config(raw, args.order, h)
    rel = str(path.relative_to(ROOT))
    row: dict = {"config": rel, "order": args.order, "element_size_m": h}
    stem = rel.replace("/", "_").removesuffix(".toml")
    mesh_only = {k: v for k, v in cfg.items()
                 if k in ("domain", "mesh", "tunnel", "layers", "materials", "absorbing")}
    vtu = work / f"{stem}.vtu"
    row["mesh"], tail = _vtts("mesh", mesh_only, work / f"{stem}_mesh.toml", vtu)
    if tail is None:
        return row
    m = meshio.read(vtu)
    cells = {c.type: len(c.data) for c in m.cells}
    n_el = re.search(r"([\d,]+) (?:order-\d+ GLL )?elements", tail)
    row["mesh"].update(points=int(len(m.points)), cells=cells,
                       report_elements=int(n_el.group(1).replace(",", "")) if n_el else None)
    row["mesh"]["ok"] = bool(n_el) and sum(cells.values()) == row["mesh"]["report_elements"]
    if any(t in raw for t in OTHER_COMMANDS) or "receivers" not in raw:
        row["soil"] = "not a `vtts soil` config: meshed only"
        return row
    soil = dict(cfg)
    soil["time"] = {**cfg.get("time", {}), "duration": args.duration, "dt": "auto"}
    soil["output"] = {**cfg.get("output", {}), "figure": False}
    out = work / f"{stem}_soil"
    row["soil"], tail = _vtts("soil", soil, work / f"{stem}_soil.toml", out)
    if tail is None:
        return row
    rec = np.load(out / "receivers.npz")
    summary = json.loads((out / "summary.json").read_text())
    resolved = json.loads((out / "config.resolved.json").read_text())
    ts = resolved["derived"].get("time_stepping", {})
    disp = np.asarray(rec["displacement"], float)
    row["soil"].update(
        steps=int(summary["steps_done"]), dt_s=float(summary["dt"]), receivers=int(disp.shape[0]),
        finite=bool(np.isfinite(disp).all()), peak_displacement_m=float(np.abs(disp).max()),
        scheme=ts.get("scheme"),
        spectral_radius=(ts.get("stability") or {}).get("spectral_radius"),
        unknowns=int(summary["mesh"]["n_dofs"]))
    return row


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--order", type=int, default=3)
    ap.add_argument("--element-size", type=float, default=3.0)
    ap.add_argument("--halfspace-element-size", type=float, default=2.0)
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--configs", nargs="*", help="paths under configs/ (default: all)")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/sem_shipped_configs.json"))
    args = ap.parse_args(argv)
    paths = ([ROOT / p for p in args.configs] if args.configs
             else sorted((ROOT / "configs").rglob("*.toml")))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in paths:
            if "domain" not in load_toml(path):
                continue
            row = check_config(path, args, Path(tmp))
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items()}, default=str)[:600], flush=True)
            write_json(args.json, {"command": "python benchmarks/sem_shipped_configs.py "
                                   + " ".join(argv if argv is not None else sys.argv[1:]),
                                   "rows": rows})
    return rows


if __name__ == "__main__":
    main()
