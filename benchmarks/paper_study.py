"""The paper's Section 4 study: ground vibration of the 6-car type-B train in the H = 9, 13, 17,
21 m tunnels at 60/80/100 km/h on AAR classes 1-6, several seeds each, by superposition of one
Green's-function FE run per depth (docs/response.md). Writes docs/paper_study.md, its figures and
the CSV behind each under docs/paper_study/.

    python benchmarks/paper_study.py                 # everything (Green's runs are cached)
    python benchmarks/paper_study.py --stage greens  # only the four Green's-function runs
    python benchmarks/paper_study.py --depths 13 --order 4 --damping constant_q
                                                     # H = 13 m on order 4 with constant Q
    python benchmarks/paper_study.py --hex8          # on the paper's own 1 m hex8 mesh
    python benchmarks/paper_study.py --hex8 --damping constant_q   # ... with constant Q

The paper configs (configs/paper/h*.toml: order 3 at 3 m, Rayleigh damping) are used as they
are, except: their impulse-run tables ([time], [[loads.*]], [receivers]) are dropped (the train
is the load) and the model is meshed as a half model (y >= 0): the tunnel and the two rails'
equal forces are symmetric about y = 0, so the half model is exact for this loading and half the
cost.

A variant (:class:`Variant`) changes only ``[mesh] order``, ``element_size`` and ``fmax_hz``
(which sets only the dispersion size rule), ``[solver] damping`` and ``[response] max_record``,
or (``--hex8``) puts the paper's own mesh back (with which only the damping and the record may
be given); its outputs go to ``docs/paper_study<tag>/`` and
``docs/paper_study<tag>.md`` beside the configs' own study, and its cached metrics to their own
file.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEPTHS = (13, 9, 17, 21)  # Section 4's main case first
SAMPLE_INTERVAL = 1e-3  # [s] the track model's output interval = the Green's sample interval
#: [s] the Green's records on spectral elements: the surface accelerations keep less than 1e-3
#: of their energy after 0.3 s (docs/paper_study_sem.md, the tails table). Against 1 s records at
#: H = 13 m the passage metrics agree within 1 % / 0.05 dB above the tunnel and the 1/3-octave
#: bands from 3.15 Hz up within 0.6 dB, but the bands below 2.5 Hz are the truncation's ("The
#: record length"). The default energy criterion (1e-6 of the energy, capped at 4 s) was not run
#: on them. The hex8 study's records stopped by that criterion (then at 1e-4: 0.50-0.85 s).
STUDY_MAX_RECORD = 0.5


#: Variant field -> (paper_study.py option, config table, config key)
VARIANT_KEYS = {
    "order": ("order", "mesh", "order"),
    "element_size": ("element-size", "mesh", "element_size"),
    "rule_fmax": ("rule-fmax", "mesh", "fmax_hz"),
    "damping": ("damping", "solver", "damping"),
    "max_record": ("max-record", "response", "max_record"),
}


def _config_mesh() -> dict:
    """The depth configs' own ``[mesh]`` table (configs/paper/h13.toml's; they share it)."""
    with open(ROOT / "configs" / "paper" / "h13.toml", "rb") as fh:
        return tomllib.load(fh)["mesh"]


CONFIG_MESH = _config_mesh()
#: the Variant fields that --hex8 (the paper's own mesh) sets itself
HEX8_FIXED = ("order", "element_size", "rule_fmax")
DAMPING_NAMES = {None: "Rayleigh", "rayleigh": "Rayleigh", "constant_q": "constant-Q"}


@dataclass(frozen=True)
class Variant:
    """The soil discretisation of the study: the paper configs' own (all fields None and
    ``hex8`` False), the paper's own hex8 mesh (``hex8``: benchmarks/paper_hex8.py), or the
    given element order and size [m], size-rule frequency [Hz], damping model and longest
    Green's record [s]."""

    order: int | None = None
    element_size: float | None = None
    rule_fmax: float | None = None
    damping: str | None = None
    max_record: float | None = None
    hex8: bool = False

    def __post_init__(self):
        # the paper's mesh fixes the discretisation, not the damping model or the record
        clash = [f for f, _ in self._set() if f in HEX8_FIXED]
        if self.hex8 and clash:
            raise SystemExit("--hex8 is the paper's own mesh: give it without "
                             + ", ".join(f"--{VARIANT_KEYS[f][0]}" for f in clash))

    def _set(self):
        """(field, value) of the fields given."""
        return [(f, getattr(self, f)) for f in VARIANT_KEYS if getattr(self, f) is not None]

    @property
    def tag(self) -> str:
        """'' for the configs' own discretisation, '_hex8' for the paper's mesh (with
        '_constant_q' and '_r<s>' as given), else e.g.
        '_n4_h3_constant_q' ('_r1' appended for 1 s Green's records instead of
        STUDY_MAX_RECORD's)."""
        if self.hex8:
            record = "" if self.max_record is None else f"_r{self.max_record:g}"
            damping = "" if self.damping in (None, "rayleigh") else f"_{self.damping}"
            return f"_hex8{damping}{record}".replace(".", "p")
        if not self._set():
            return ""
        order = self.order or CONFIG_MESH.get("order", 1)
        size = self.element_size or CONFIG_MESH["element_size"]
        record = ("" if self.max_record in (None, STUDY_MAX_RECORD)
                  else f"_r{self.max_record:g}")
        return f"_n{order}_h{size:g}_{self.damping or 'rayleigh'}{record}".replace(".", "p")

    def title(self) -> str:
        """' on order-N elements (h m, damping)', or ' on the paper's hex8 mesh (...)'."""
        if self.hex8:
            return (" on the paper's hex8 mesh (1 m; 0.8 m at H = 9 m; "
                    f"{DAMPING_NAMES[self.damping]} damping)")
        order = self.order or CONFIG_MESH.get("order", 1)
        size = self.element_size or CONFIG_MESH["element_size"]
        return f" on order-{order} elements ({size:g} m, {DAMPING_NAMES[self.damping]} damping)"

    def changes(self) -> str:
        """The config keys the variant sets, as text ('' for none)."""
        keys = [f"[{VARIANT_KEYS[f][1]}] {VARIANT_KEYS[f][2]} = "
                + (f'"{v}"' if isinstance(v, str) else f"{v}") for f, v in self._set()]
        if self.hex8:
            records = ("" if self.max_record is not None
                       else "; the Green's records stopped by the energy criterion")
            return (" on the paper's mesh ([mesh] order = 1, element_size = 1.0 (0.8 at H = 9 "
                    f"m), fmax_hz = 40{''.join('; ' + k for k in keys)}{records})")
        return f" with {', '.join(keys)}" if keys else ""

    def arguments(self, depths=()) -> str:
        """The paper_study.py arguments that run this variant at ``depths`` [m] ('' for the
        configs' own)."""
        args = (["--hex8"] if self.hex8 else []) + [f"--{VARIANT_KEYS[f][0]} {v}"
                                                    for f, v in self._set()]
        if args and depths:
            args.insert(0, "--depths " + " ".join(map(str, depths)))
        return "".join(" " + a for a in args)

    def apply(self, cfg: dict) -> dict:
        if self.hex8:
            from paper_hex8 import as_paper_hex8  # benchmarks/paper_hex8.py

            as_paper_hex8(cfg)
        for f, v in self._set():
            _, table, key = VARIANT_KEYS[f]
            cfg.setdefault(table, {})[key] = v
        return cfg


def paper_config(depth: int, variant: Variant = Variant()) -> dict:
    """configs/paper/h{depth}.toml as a vtts run config (see the module docstring)."""
    with open(ROOT / "configs" / "paper" / f"h{depth}.toml", "rb") as fh:
        cfg = tomllib.load(fh)
    for k in ("time", "loads", "receivers", "train_loads", "output"):
        cfg.pop(k, None)
    cfg["domain"]["half_model"] = True
    cfg["response"] = {"map": True, "map_x_half_length": 20.0, "map_x_step": 2.0}
    if not variant.hex8:
        cfg["response"]["max_record"] = STUDY_MAX_RECORD
    return variant.apply(cfg)


def greens_for(depth: int, progress: bool = True, variant: Variant = Variant()):
    """The Green's functions of the study's model at ``depth`` [m] (cached)."""
    return greens_of(paper_config(depth, variant), progress)


def greens_of(cfg: dict, progress: bool = True):
    """(run config, soil model, Green's functions, cache path, reused, model build wall [s]) of
    a :func:`paper_config` dict: its Green's functions from its ``[response] cache_dir`` if they
    are there, else computed and cached."""
    from vtts_jax.response.config import parse_run_config
    from vtts_jax.response.greens import cached_greens
    from vtts_jax.response.model import build_soil

    rc = parse_run_config(cfg, ROOT / "configs" / "paper")
    t0 = time.perf_counter()
    sm = build_soil(rc, SAMPLE_INTERVAL)
    mesh_s = time.perf_counter() - t0
    g, path, reused = cached_greens(sm.mesh, sm.materials_table, sm.materials, sm.setup,
                                    rc.response["cache_dir"], progress=progress)
    return rc, sm, g, path, reused, mesh_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", choices=("greens", "all"), default="all")
    ap.add_argument("--depths", type=int, nargs="*", default=list(DEPTHS))
    ap.add_argument("--order", type=int, default=None, help="[mesh] order (default: config's)")
    ap.add_argument("--element-size", type=float, default=None, help="[mesh] element_size [m]")
    ap.add_argument("--rule-fmax", type=float, default=None,
                    help="[mesh] fmax_hz [Hz]: sets only the element-size rule")
    ap.add_argument("--damping", choices=("rayleigh", "constant_q"), default=None)
    ap.add_argument("--max-record", type=float, default=None, help="[response] max_record [s]")
    ap.add_argument("--hex8", action="store_true",
                    help="the paper's own hex8 mesh (benchmarks/paper_hex8.py) instead of the "
                         "configs' order-3 elements")
    ap.add_argument("--load-note", default=None,
                    help="what else ran on the machine beside the runs (for the report)")
    args = ap.parse_args(argv)
    variant = Variant(**{f: getattr(args, f) for f in VARIANT_KEYS}, hex8=args.hex8)
    keys = {}
    for h in args.depths:
        _, sm, g, path, reused, mesh_s = greens_for(h, variant=variant)
        keys[h] = g.key
        print(f"H = {h} m: {sm.mesh.n_elements} elements, G {g.displacement.shape}, "
              f"record {g.info['record_length_s']:.3f} s, wall {g.info.get('wall_s', 0):.0f} s"
              f"{' (cached)' if reused else ''} -> {path}", flush=True)
    if args.stage == "greens":
        return 0
    from study_report import run_study  # noqa: E402  (benchmarks/study_report.py)

    return run_study(args.depths, variant, greens_keys=keys, load_note=args.load_note)


if __name__ == "__main__":
    sys.exit(main())
