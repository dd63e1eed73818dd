"""One name for a method combination, shared by every experiment driver.

A :class:`Method` is element × stiffness × strain recovery × basis × integration ×
locking × solution mode × the inner boundary condition of the cylinder.  Its
:attr:`~Method.label` (``q4-knon-gimp-dm_cmpm-gauss``) names it in tables, CSV files and
progress lines; :attr:`~Method.paper_label` is the legend of the paper's figures
(``CMPM-kconst``).  The choice lists of the studies come from the registries
(:func:`studied_bases`, :func:`studied_recoveries`), so a new basis or recovery joins the
comparisons without editing them.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..basis import BASES
from ..problem import Settings
from ..recovery import RECOVERIES

#: the order of the paper's comparison tables: the standard basis first, then by family
_BASIS_ORDER = ("standard", "gimp", "cpdi", "cpdi2", "bspline")
#: registered bases the studies leave out: cpGIMP is GIMP with its domains stretched each
#: step (docs/bases-and-mappings.md), so the studies' GIMP rows already stand for it
NOT_STUDIED = ("cpgimp",)
#: the Q8 composite functions on quartic 17-node sub-regions (docs/recovery.md), as a
#: recovery name of its own in the studies
CMPM_Q17 = "cmpm-q17"


def studied_bases() -> tuple[str, ...]:
    """Every registered basis but :data:`NOT_STUDIED`, the paper's order first."""
    names = [b for b in BASES.names() if b not in NOT_STUDIED]
    return tuple(sorted(names, key=lambda b: (_order(b, _BASIS_ORDER), b)))


def studied_recoveries() -> tuple[str, ...]:
    """Every registered recovery, the standard and the composite strain first."""
    order = ("standard", "cmpm", "dm", "dm_cmpm")
    return tuple(sorted(RECOVERIES.names(), key=lambda r: (_order(r, order), r)))


def _order(name: str, order: tuple[str, ...]) -> int:
    return order.index(name) if name in order else len(order)


@dataclass(frozen=True)
class Method:
    """One combination of the method choices.

    ``recovery`` is a registered recovery or :data:`CMPM_Q17`; ``bc`` is the cylinder's
    inner condition (``grid`` nodes or the ``surface``-following markers); ``solution``
    ``paper`` (one solve per step) or ``newton``; ``locking`` ``none`` or ``bbar``;
    ``strain`` ``small`` or ``finite`` (Newton only).
    """

    element: str
    stiffness: str
    recovery: str
    basis: str = "standard"
    integration: str = "mp"
    locking: str = "none"
    solution: str = "paper"
    bc: str = "grid"
    strain: str = "small"
    #: material points per cell and direction (2: the 2×2 Gauss points)
    per_cell: int = 2

    @property
    def label(self) -> str:
        """e.g. ``q4-kconst-cmpm``, ``q4-knon-gimp-cmpm``, ``q4-knon-dm-gauss``,
        ``q4-knon-standard-bbar``, ``q4-knon-cmpm-surface``, ``q8-knon-standard-p3`` (3×3
        points per cell; defaults left out)."""
        parts = [self.element, self.stiffness]
        if self.basis != "standard":
            parts.append(self.basis)
        parts.append(self.recovery)
        if self.integration != "mp":
            parts.append(self.integration)
        if self.locking != "none":
            parts.append(self.locking)
        if self.bc != "grid":
            parts.append(self.bc)
        if self.strain != "small":
            parts.append(self.strain)
        if self.per_cell != 2:
            parts.append(f"p{self.per_cell}")
        return "-".join(parts)

    @property
    def paper_label(self) -> str:
        """The legend of the paper's figures: ``MPM-kconst``, ``CMPM-knon``,
        ``CMPM17-knon(grid)`` (the paper's own conditions, kconst with grid nodes and knon
        with surface markers, unmarked)."""
        rec = {"standard": "MPM", "cmpm": "CMPM", CMPM_Q17: "CMPM17"}[self.recovery]
        usual = (self.stiffness, self.bc) in (("kconst", "grid"), ("knon", "surface"))
        return f"{rec}-{self.stiffness}" + ("" if usual else f"({self.bc})")

    @property
    def rec(self) -> tuple[str, str]:
        """(registered recovery, cmpm Q8 sub-regions) for the problem case classes."""
        if self.recovery == CMPM_Q17:
            return "cmpm", "quartic17"
        return self.recovery, "serendipity8"

    def settings(self) -> Settings:
        """The problem settings of this method."""
        rec, q8 = self.rec
        opts: dict[str, object] = {"q8": q8} if rec in ("cmpm", "dm_cmpm") else {}
        return Settings(
            self.stiffness, self.basis, rec, opts, integration=self.integration,
            solution=self.solution, locking=self.locking, strain=self.strain,
        )  # fmt: skip
