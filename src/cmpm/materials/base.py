"""Material protocol and registry.

A material maps a strain increment (n, 4) to a stress update, vectorised over points, and
provides the tangent (4, 4) or (n, 4, 4) used in the stiffness.  It never knows the
analysis type: stresses and strains use the 4-slot order of :mod:`cmpm.voigt`.
"""

from __future__ import annotations

from typing import Any, Protocol

from .._types import FloatArray
from ..registry import Registry


class Material(Protocol):
    """What the solver needs from a constitutive model."""

    @property
    def name(self) -> str:
        """Registry name."""
        ...

    def tangent(self, stress: FloatArray, state: dict[str, FloatArray]) -> FloatArray:
        """Tangent stiffness, (4, 4) shared by all points or (n, 4, 4) [kPa]."""
        ...

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        """New stress (n, 4) [kPa] and state for strain increments (n, 4); pure function."""
        ...


MATERIALS: Registry[Any] = Registry("material type")


def get_material(name: str, **params: object) -> Material:
    """Build a material by registry name with its parameters (validated)."""
    mat: Material = MATERIALS.get(name, **params)
    return mat
