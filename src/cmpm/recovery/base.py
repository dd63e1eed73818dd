"""Recovery protocol: which functions turn nodal Δu into the strain increment at a point.

The stiffness, forces and position update always use the basis functions (P17 §3: the
original FE shape functions form the stiffness); a recovery only changes step 5 of
spec §2.4, Δε_p = B*(x_p) Δu*.
"""

from __future__ import annotations

from typing import Protocol

from .._types import BoolArray, FloatArray
from ..basis.base import Interactions
from ..grid.structured import Location, StructuredGrid
from ..registry import Registry


class Recovery(Protocol):
    """A stress-recovery strategy."""

    name: str

    def interactions(
        self,
        grid: StructuredGrid,
        basis: Interactions,
        position: FloatArray,
        location: Location,
        known_nodes: BoolArray,
    ) -> Interactions:
        """Node sets, values and gradients used for Δε at each point.

        Parameters
        ----------
        grid : the background grid.
        basis : the basis interactions of the same points (what the stiffness used).
        position : (n, 2) start-of-step positions.
        location : cells and local coordinates of the points.
        known_nodes : (n_node,) bool, nodes whose Δu is known this step.
        """
        ...


RECOVERIES: Registry[Recovery] = Registry("recovery")


def get_recovery(name: str, **options: object) -> Recovery:
    """Recovery by registry name, with its options (e.g. ``layers``, ``variant`` for cmpm)."""
    return RECOVERIES.get(name, **options)
