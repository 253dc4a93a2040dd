"""The ``[absorbing]`` table: the settings of the soil model's outer boundary, the graded
damping layer with Lysmer dashpots (:mod:`~vtts_jax.soil.boundary.absorbing`) or the stabilised
CFS PML (:mod:`~vtts_jax.soil.boundary.pml`). No JAX (the config checks import it)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

from vtts_jax.config_schema import ConfigTable, option


@dataclass(frozen=True)
class AbsorbingSpec(ConfigTable):
    """Settings of the absorbing boundary (the ``[absorbing]`` config table).

    Attributes:
        enabled: False for a model with free (or fixed) outer faces.
        thickness: layer thickness L [m] (default 5 m, the paper's infinite-element layer).
        power: grading power p of ``d(s) = d_max (s/L)^p`` (kind "damping"; linear, the best
            of 0.5, 1, 2, 3 measured in docs/soil_solver.md).
        reflection: target theoretical normal-incidence reflection R of the damping layer
            alone (kind "damping"; the dashpots do more).
        reference_speed: "cs" or "cp": the wave speed c in ``d_max = (p+1) c ln(1/R) / L``
            (kind "damping").
        dashpots: add Lysmer--Kuhlemeyer dashpots on the outer faces.
        kind: "damping" (graded damping, :mod:`vtts_jax.soil.boundary.absorbing`) or "pml"
            (stretched-coordinate PML, :mod:`vtts_jax.soil.boundary.pml`). The PML is within 5 %
            of a twice-larger model and the paper configs set it, but it costs over twice the time
            per step and its stability is measured only for nu <= 0.37 and 1 m elements
            (docs/soil_pml.md, "Known limits"); the damping layer is stable for any soil.
        pml_reflection: theoretical reflection R of the continuous PML,
            ``d_0 = (n + 1) Cp ln(1/R) / (2 L)`` (stronger layers grow with nu ~ 0.37,
            docs/soil_pml.md, "Stability constants").
        pml_power: grading power n of ``d(s) = d_0 (s/L)^n``.
        pml_alpha_hz: CFS frequency f_a [Hz], ``alpha = 2 pi f_a`` (0: classical PML); with
            pml_stiffness_xi it removes the discrete PML's growing modes (alpha the
            low-frequency one at edges, beta K the grid-scale one). Hex8's only.
        pml_sem_alpha_hz: the CFS frequency on order-N elements (``mesh.order`` > 1), default
            20 Hz: at 10 Hz the order-N PML has a growing mode along the edges where two
            layers meet (about 10 /s at N = 2, 3 and 4 on 60-100 m edges, whatever the step),
            which 20 Hz removes on edges to 200 m (docs/soil_pml.md, "Order N"). The set-up
            refuses a layer whose ``d_0 / (2 pi f_a)`` is above 7 (stiff soils: nu > 0.45 at
            the defaults).
        pml_stiffness_xi: stabilising Rayleigh ``beta K`` in the PML elements, as the damping
            ratio at each element's grid frequency ``2 Cp / h``: ``beta_e = xi h / Cp`` [s].
        pml_stiffness_power: grading power of that beta over the depth (0: constant; linear by
            default, since its jump at the layer's face reflects).
        pml_sem_stiffness_xi: the same stabilising beta on order-N elements (``mesh.order`` > 1),
            as the damping ratio at the grid frequency ``2 Cp N / h`` of the mean GLL spacing;
            default 0: with the default alpha the order-N PML decays without it in every
            measured case, it does not remove the long-edge mode, and with 0.35 the step is
            2.3-2.5x shorter where the layer's elements govern it
            (docs/soil_pml.md, "Order N"). ``pml_stiffness_xi`` is hex8's only.

    The PML defaults (R = 3e-2, alpha 10 Hz, xi 0.35 with beta graded linearly) are stable in
    every measured case (nu = 1/3 and 0.37; 2 m layers: spectral radius; 5 m layer and a
    reduced tunnel model with the paper's layers: noise-seeded 20,000-step runs at the soil's
    own step and at the lining-governed one) and meet the 5 % criterion (docs/soil_pml.md).
    """

    TABLE: ClassVar[str] = "absorbing"
    enabled: bool = option(True)
    thickness: float = option(5.0, unit="m", positive=True)
    power: float = option(1.0, lo=0.0, hi=8.0)
    reflection: float = option(0.5, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    reference_speed: str = option("cs", choices=("cs", "cp"))
    dashpots: bool = option(True)
    kind: str = option("damping", choices=("damping", "pml"))
    pml_reflection: float = option(3e-2, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    pml_power: float = option(2.0, lo=0.0, hi=8.0)
    pml_alpha_hz: float = option(10.0, unit="Hz", lo=0.0, hi=1000.0)
    pml_stiffness_xi: float = option(0.35, lo=0.0, hi=2.0)
    pml_stiffness_power: float = option(1.0, lo=0.0, hi=8.0)
    pml_sem_stiffness_xi: float = option(0.0, lo=0.0, hi=2.0)
    pml_sem_alpha_hz: float = option(20.0, unit="Hz", lo=0.0, hi=1000.0)

    def pml_spec(self, order: int = 1):
        """The :class:`vtts_jax.soil.boundary.pml_geometry.PMLSpec` of these settings for
        elements of ``order`` (the CFS frequency and the stabilising beta:
        ``pml_alpha_hz`` and ``pml_stiffness_xi`` at order 1, ``pml_sem_alpha_hz`` and
        ``pml_sem_stiffness_xi`` above)."""
        from vtts_jax.soil.boundary.pml_geometry import PMLSpec

        return PMLSpec(
            self.thickness, self.pml_reflection, self.pml_power,
            self.pml_alpha_hz if order <= 1 else self.pml_sem_alpha_hz,
            self.pml_stiffness_xi if order <= 1 else self.pml_sem_stiffness_xi,
            self.pml_stiffness_power,
        )

    def unused_pml_keys(self, order: int) -> str | None:
        """A warning's text naming the PML keys set away from their defaults that elements of
        ``order`` do not read (``pml_alpha_hz`` and ``pml_stiffness_xi`` above order 1, their
        ``pml_sem_*`` twins at order 1), or None."""
        pairs = (("pml_alpha_hz", "pml_sem_alpha_hz"),
                 ("pml_stiffness_xi", "pml_sem_stiffness_xi"))
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        words = []
        for hex8, sem in pairs:
            unread, read = (hex8, sem) if order > 1 else (sem, hex8)
            if getattr(self, unread) != defaults[unread]:
                words.append(f"config key 'absorbing.{unread}' = {getattr(self, unread):g} is "
                             f"not read at mesh.order = {order}: its PML reads "
                             f"'absorbing.{read}' = {getattr(self, read):g}")
        return "; ".join(words) if words else None

    def d_max_factor(self) -> float:
        """``(p + 1) ln(1/R) / L`` [1/m]: d_max = this times the reference speed [1/s]."""
        return (self.power + 1.0) * math.log(1.0 / self.reflection) / self.thickness
