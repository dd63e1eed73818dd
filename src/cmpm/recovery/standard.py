"""Standard MPM recovery: the point's own cell (basis) functions."""

from __future__ import annotations

from dataclasses import dataclass

from .._types import BoolArray, FloatArray
from ..basis.base import Interactions
from ..grid.structured import Location, StructuredGrid
from .base import RECOVERIES, RecoveryContext, interaction_strain


@RECOVERIES.register("standard")
@dataclass(frozen=True)
class StandardRecovery:
    """Δε_p = B_e(x_p) Δu_e with the basis functions of the point (docs/algorithm.md)."""

    name: str = "standard"

    def strain(self, ctx: RecoveryContext) -> FloatArray:
        """Δε = B*(x_p) Δu* with this recovery's functions."""
        return interaction_strain(self, ctx)

    def interactions(
        self,
        grid: StructuredGrid,
        basis: Interactions,
        position: FloatArray,
        location: Location,
        known_nodes: BoolArray,
    ) -> Interactions:
        """The basis interactions themselves."""
        return basis
