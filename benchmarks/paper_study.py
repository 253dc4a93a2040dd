"""The paper's Section 4 study: ground vibration of the 6-car type-B train in the H = 9, 13, 17,
21 m tunnels at 60/80/100 km/h on AAR classes 1-6, several seeds each, by superposition of one
Green's-function FE run per depth (docs/response.md). Writes docs/paper_study.md, its figures and
the CSV behind each under docs/paper_study/.

    python benchmarks/paper_study.py                 # everything (Green's runs are cached)
    python benchmarks/paper_study.py --stage greens  # only the four Green's-function runs
    python benchmarks/paper_study.py --depths 13 --order 3 --element-size 3 --rule-fmax 24 \
        --damping constant_q --max-record 0.5    # H = 13 m on spectral elements

The paper configs (configs/paper/h*.toml) are used as they are, except: their impulse-run tables
([time], [[loads.*]], [receivers]) are dropped (the train is the load) and the model is meshed as
a half model (y >= 0): the tunnel and the two rails' equal forces are symmetric about y = 0, so
the half model is exact for this loading and half the cost.

A spectral-element variant (``--order`` > 1, :class:`Variant`) changes only ``[mesh] order``,
``element_size`` and ``fmax_hz`` (which sets only the dispersion size rule), ``[solver]
damping`` and ``[response] max_record``; its outputs go to ``docs/paper_study<tag>/`` and
``docs/paper_study<tag>.md`` beside the hex8 study's, and its cached metrics to their own file.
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


#: Variant field -> (paper_study.py option, config table, config key)
VARIANT_KEYS = {
    "order": ("order", "mesh", "order"),
    "element_size": ("element-size", "mesh", "element_size"),
    "rule_fmax": ("rule-fmax", "mesh", "fmax_hz"),
    "damping": ("damping", "solver", "damping"),
    "max_record": ("max-record", "response", "max_record"),
}


@dataclass(frozen=True)
class Variant:
    """The soil discretisation of the study: the paper configs' own (all fields None) or the
    given element order and size [m], size-rule frequency [Hz], damping model and longest
    Green's record [s]."""

    order: int | None = None
    element_size: float | None = None
    rule_fmax: float | None = None
    damping: str | None = None
    max_record: float | None = None

    def _set(self):
        """(field, value) of the fields given."""
        return [(f, getattr(self, f)) for f in VARIANT_KEYS if getattr(self, f) is not None]

    @property
    def tag(self) -> str:
        """'' for the configs' own discretisation, else e.g. '_n3_h3_constant_q'."""
        if not self._set():
            return ""
        size = "cfg" if self.element_size is None else f"{self.element_size:g}"
        return f"_n{self.order or 1}_h{size}_{self.damping or 'rayleigh'}".replace(".", "p")

    def title(self) -> str:
        """' on order-N elements (h m, damping)' for a variant, '' for the configs' own."""
        if not self.tag:
            return ""
        size = "the config's size" if self.element_size is None else f"{self.element_size:g} m"
        return (f" on order-{self.order or 1} elements ({size}, "
                f"{(self.damping or 'rayleigh').replace('_', '-')} damping)")

    def changes(self) -> str:
        """The config keys the variant sets, as text ('' for none)."""
        keys = [f"[{VARIANT_KEYS[f][1]}] {VARIANT_KEYS[f][2]} = "
                + (f'"{v}"' if isinstance(v, str) else f"{v}") for f, v in self._set()]
        return f" with {', '.join(keys)}" if keys else ""

    def arguments(self, depths=()) -> str:
        """The paper_study.py arguments that run this variant at ``depths`` [m] ('' for the
        configs' own)."""
        args = [f"--{VARIANT_KEYS[f][0]} {v}" for f, v in self._set()]
        if args and depths:
            args.insert(0, "--depths " + " ".join(map(str, depths)))
        return "".join(" " + a for a in args)

    def apply(self, cfg: dict) -> dict:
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
    return variant.apply(cfg)


def greens_for(depth: int, progress: bool = True, variant: Variant = Variant()):
    from vtts_jax.response.config import parse_run_config
    from vtts_jax.response.greens import cached_greens
    from vtts_jax.response.model import build_soil

    rc = parse_run_config(paper_config(depth, variant), ROOT / "configs" / "paper")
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
    ap.add_argument("--load-note", default=None,
                    help="what else ran on the machine beside the runs (for the report)")
    args = ap.parse_args(argv)
    variant = Variant(**{f: getattr(args, f) for f in VARIANT_KEYS})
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
