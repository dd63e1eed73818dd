"""Double mapping (DM) and DM with composite back-mapping (DM-C), after P20 (inferred;
docs/bases-and-mappings.md).

After the strain increments Δε_p of the basis (the standard recovery) are formed, they are
mapped to the nodes, volume-weighted with the basis functions S (FE for the standard basis,
S_ip for GIMP — the DM-G form follows from the basis choice),

  Δε_i = Σ_p S_ip V_p Δε_p / Σ_p S_ip V_p        (nodes with Σ_p S_ip V_p = 0 are skipped)

and back to the points, with the basis functions (``dm``: DM, DM-G) or with the CMPM
composite functions (``dm_cmpm``: DM-C, DM-GC):

  Δε_p^DM = Σ_i S̃_ip Δε_i.

Increments are mapped, not totals, so the history is not smoothed again every step; mapping
Δε before the constitutive call is the "strain smoothing" form, identical to mapping Δσ for
linear elasticity with one material.  Composite functions have negative lobes, so they are
used only for the back map (never as averaging weights).

Boundary bias: the forward map is exact for constant fields and, with a symmetric point
layout, for linear fields at interior nodes; at boundary nodes it is biased (≈4 % of the
range of a linear field in 1-D, docs/bases-and-mappings.md), so DM smooths but degrades
boundary stresses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._types import FloatArray
from ..basis.base import Basis
from ..errors import CmpmInputError
from ..grid.structured import StructuredGrid
from ..kinematics import Kinematics
from ..points import MaterialPoints
from .base import RECOVERIES, RecoveryContext, interaction_strain
from .composite import CompositeRecovery
from .standard import StandardRecovery

#: nodes whose weight Σ S V is below this fraction of the largest are skipped
WEIGHT_TOLERANCE = 1e-12


def forward_map(ctx: RecoveryContext, values: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Volume-weighted nodal averages (n_node, c) of point values (n, c), and the valid mask."""
    n_nodes = ctx.grid.n_nodes
    w = ctx.basis.scatter(ctx.volume[:, None], n_nodes)[:, 0]  # Σ_p S_ip V_p
    num = ctx.basis.scatter(values * ctx.volume[:, None], n_nodes)
    valid = w > WEIGHT_TOLERANCE * max(float(w.max()), 1e-300)
    out = np.zeros_like(num)
    out[valid] = num[valid] / w[valid, None]
    return out, valid


@RECOVERIES.register("dm")
@dataclass(frozen=True)
class DoubleMapping:
    """DM: point → node → point with the basis functions (DM-G with GIMP;
    docs/bases-and-mappings.md)."""

    name: str = "dm"

    def strain(self, ctx: RecoveryContext) -> FloatArray:
        """Δε_p^DM = Σ_i S_ip Δε_i."""
        return self.smooth(ctx, interaction_strain(StandardRecovery(), ctx))

    def smooth(self, ctx: RecoveryContext, values: FloatArray) -> FloatArray:
        """Point values (n, c) mapped to the nodes and back with the basis functions."""
        nodal, _ = forward_map(ctx, values)
        return np.einsum("pk,pkc->pc", ctx.basis.N, nodal[ctx.basis.node])


@RECOVERIES.register("dm_cmpm")
@dataclass(frozen=True)
class DoubleMappingComposite:
    """DM-C: forward with the basis functions, back with the CMPM composite functions."""

    layers: int = 1
    variant: str = "lagrange"
    q8: str = "serendipity8"
    name: str = "dm_cmpm"
    _cmpm: CompositeRecovery = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_cmpm", CompositeRecovery(self.layers, self.variant, self.q8))

    def strain(self, ctx: RecoveryContext) -> FloatArray:
        """Δε_p = Σ_i Ñ_i(x_p) Δε_i with the composite Ñ over nodes that received values."""
        return self.smooth(ctx, interaction_strain(StandardRecovery(), ctx))

    def smooth(self, ctx: RecoveryContext, values: FloatArray) -> FloatArray:
        """Point values (n, c) mapped to the nodes with the basis and back with Ñ."""
        nodal, valid = forward_map(ctx, values)
        known = ctx.known & valid
        rec = self._cmpm.interactions(ctx.grid, ctx.basis, ctx.position, ctx.location, known)
        out = np.einsum("pk,pkc->pc", rec.N, nodal[rec.node])
        # a point whose own cell has a node that received no value (e.g. a CPDI domain that
        # has left its cell) falls back to the basis back-map (DM) for that point
        bad = ~np.all(known[ctx.grid.cells[ctx.location.cell]], axis=1)
        if bad.any():
            b = ctx.basis
            out[bad] = np.einsum("pk,pkc->pc", b.N[bad], nodal[b.node[bad]])
        return out


#: output smoothers: recoveries that can map committed point values (never fed back)
SMOOTHERS = ("dm", "dm_cmpm")


def smooth_stress(
    name: str,
    grid: StructuredGrid,
    kinematics: Kinematics,
    basis: Basis,
    points: MaterialPoints,
    **options: object,
) -> FloatArray:
    """The points' committed stresses (n, 4) smoothed by double mapping, for output.

    ``dm``: σ_p → σ_i = Σ_p S_ip V_p σ_p / Σ_p S_ip V_p → Σ_i S_ip σ_i with the basis
    functions; ``dm_cmpm``: back with the CMPM composite functions (``options``: ``layers``,
    ``variant``, ``q8``).  Nothing is fed back into the run.
    """
    if name not in SMOOTHERS:
        raise CmpmInputError("smoothing", name, f"must be one of {', '.join(SMOOTHERS)}")
    smoother = RECOVERIES.get(name, **options)
    loc = grid.locate(points.position)
    inter = basis.interactions(grid, points.position, loc.cell, loc.local, basis.geometry(points))
    known = inter.touched_nodes(grid.n_nodes)
    ctx = RecoveryContext(
        grid, kinematics, inter, points.position, points.volume, loc, known,
        np.zeros((grid.n_nodes, 2)),
    )  # fmt: skip
    assert isinstance(smoother, DoubleMapping | DoubleMappingComposite)
    return smoother.smooth(ctx, points.stress)
