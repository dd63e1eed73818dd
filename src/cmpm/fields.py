"""Evaluate recovered fields at arbitrary points from a step's nodal solution."""

from __future__ import annotations

import numpy as np

from ._types import BoolArray, FloatArray
from .basis.base import BASES
from .grid.structured import StructuredGrid
from .kinematics import Kinematics
from .recovery.base import InteractionRecovery


def strain_at(
    grid: StructuredGrid,
    kinematics: Kinematics,
    recovery: InteractionRecovery,
    du: FloatArray,
    known: BoolArray,
    x: FloatArray,
    basis: str = "standard",
) -> FloatArray:
    """Strain increments (n, 4) that ``recovery`` gives at points ``x`` (n, 2) for nodal ``du``.

    Used to draw the stress *inside* cells (P17 Fig. 2), not only at material points.
    """
    x = np.asarray(x, float).reshape(-1, 2)
    loc = grid.locate(x)
    inter = BASES.get(basis).interactions(grid, x, loc.cell, loc.local)
    rec = recovery.interactions(grid, inter, x, loc, known)
    return kinematics.strain_at(rec, du, x)
