"""Recovery protocol: which functions turn nodal Δu into the strain increment at a point.

The stiffness, forces and position update always use the basis functions (P17 §3: the
original FE shape functions form the stiffness); a recovery only changes step 5 of
docs/algorithm.md, Δε_p = B*(x_p) Δu*.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from .._types import BoolArray, FloatArray
from ..basis.base import Interactions
from ..grid.structured import Location, StructuredGrid
from ..kinematics import Kinematics
from ..registry import Registry


@dataclass(frozen=True)
class RecoveryContext:
    """What a recovery may use to form the strain increments of a step.

    Attributes
    ----------
    grid, kinematics : the background grid and analysis type.
    basis : the basis interactions of the points (what the stiffness used).
    position : (n, 2) start-of-step positions; volume : (n,) start-of-step volumes.
    location : cells and local coordinates of the points.
    known : (n_node,) nodes whose Δu is known this step.
    du : (n_node, 2) nodal displacement increments.
    """

    grid: StructuredGrid
    kinematics: Kinematics
    basis: Interactions
    position: FloatArray
    volume: FloatArray
    location: Location
    known: BoolArray
    du: FloatArray


class Recovery(Protocol):
    """A stress-recovery strategy."""

    @property
    def name(self) -> str:
        """Registry name."""
        ...

    def strain(self, ctx: RecoveryContext) -> FloatArray:
        """Strain increments (n, 4) at the points (docs/algorithm.md)."""
        ...


class InteractionRecovery(Recovery, Protocol):
    """A recovery defined by point functions (standard, cmpm): Δε = B*(x_p) Δu*.

    Double mapping is a :class:`Recovery` but not an interaction recovery (it is global).
    """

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


def interaction_strain(recovery: InteractionRecovery, ctx: RecoveryContext) -> FloatArray:
    """Δε = B*(x_p) Δu* for a recovery that defines ``interactions`` (standard, cmpm)."""
    rec = recovery.interactions(ctx.grid, ctx.basis, ctx.position, ctx.location, ctx.known)
    return ctx.kinematics.strain_at(rec, ctx.du, ctx.position)


RECOVERIES: Registry[Recovery] = Registry("recovery")


def get_recovery(name: str, **options: object) -> Recovery:
    """Recovery by registry name, with its options (e.g. ``layers``, ``variant`` for cmpm)."""
    return RECOVERIES.get(name, **options)
