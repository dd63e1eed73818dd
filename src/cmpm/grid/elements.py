"""Reference elements Q4 (bilinear) and Q8 (quadratic serendipity), docs/conventions.md

Local node order (counter-clockwise corners, then mid-sides):

* Q4: (-1,-1), (1,-1), (1,1), (-1,1)
* Q8: the four Q4 corners, then (0,-1), (1,0), (0,1), (-1,0)

Shape functions take local coordinates ``xi, eta`` of any common shape (...) and return
``N`` of shape (..., n_en) and ``dN`` of shape (..., n_en, 2) with ``dN[..., a, 0] =
∂N_a/∂ξ`` and ``dN[..., a, 1] = ∂N_a/∂η``.  Evaluation outside [-1, 1]² is allowed
(polynomial extrapolation, used by the surface-following boundary condition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._types import FloatArray
from ..errors import CmpmInputError


@dataclass(frozen=True)
class ReferenceElement:
    """A 2-D reference element on [-1, 1]².

    Attributes
    ----------
    name : str
        ``"q4"`` or ``"q8"``.
    local_nodes : (n_en, 2) array
        Local coordinates of the element nodes, in connectivity order.
    """

    name: str
    local_nodes: FloatArray

    @property
    def n_nodes(self) -> int:
        """Nodes per element (n_en)."""
        return int(self.local_nodes.shape[0])

    def shape(self, xi: FloatArray, eta: FloatArray) -> FloatArray:
        """Shape function values N(ξ, η), shape (..., n_en)."""
        return _shape(self.name, self.local_nodes, np.asarray(xi, float), np.asarray(eta, float))

    def dshape(self, xi: FloatArray, eta: FloatArray) -> FloatArray:
        """Local derivatives [∂N/∂ξ, ∂N/∂η], shape (..., n_en, 2)."""
        return _dshape(self.name, self.local_nodes, np.asarray(xi, float), np.asarray(eta, float))


_Q4_NODES = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
_Q8_NODES = np.vstack([_Q4_NODES, [[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]])


def _shape(name: str, nodes: FloatArray, xi: FloatArray, eta: FloatArray) -> FloatArray:
    xa, ea = nodes[:, 0], nodes[:, 1]
    x = xi[..., None]
    e = eta[..., None]
    if name == "q4":
        return 0.25 * (1 + x * xa) * (1 + e * ea)
    N = np.empty((*np.broadcast(xi, eta).shape, 8))
    c = slice(0, 4)
    N[..., c] = 0.25 * (1 + x * xa[c]) * (1 + e * ea[c]) * (x * xa[c] + e * ea[c] - 1)
    # mid-sides with ξ_a = 0 (local nodes 4, 6) and with η_a = 0 (local nodes 5, 7)
    for a in (4, 6):
        N[..., a] = 0.5 * (1 - xi**2) * (1 + eta * ea[a])
    for a in (5, 7):
        N[..., a] = 0.5 * (1 + xi * xa[a]) * (1 - eta**2)
    return N


def _dshape(name: str, nodes: FloatArray, xi: FloatArray, eta: FloatArray) -> FloatArray:
    xa, ea = nodes[:, 0], nodes[:, 1]
    x = xi[..., None]
    e = eta[..., None]
    shape = np.broadcast(xi, eta).shape
    dN = np.empty((*shape, nodes.shape[0], 2))
    if name == "q4":
        dN[..., 0] = 0.25 * xa * (1 + e * ea)
        dN[..., 1] = 0.25 * ea * (1 + x * xa)
        return dN
    c = slice(0, 4)
    dN[..., c, 0] = 0.25 * xa[c] * (1 + e * ea[c]) * (2 * x * xa[c] + e * ea[c])
    dN[..., c, 1] = 0.25 * ea[c] * (1 + x * xa[c]) * (x * xa[c] + 2 * e * ea[c])
    for a in (4, 6):
        dN[..., a, 0] = -xi * (1 + eta * ea[a])
        dN[..., a, 1] = 0.5 * ea[a] * (1 - xi**2)
    for a in (5, 7):
        dN[..., a, 0] = 0.5 * xa[a] * (1 - eta**2)
        dN[..., a, 1] = -eta * (1 + xi * xa[a])
    return dN


ELEMENTS: dict[str, ReferenceElement] = {
    "q4": ReferenceElement("q4", _Q4_NODES),
    "q8": ReferenceElement("q8", _Q8_NODES),
}


def get_element(name: str) -> ReferenceElement:
    """Reference element by name (``"q4"`` or ``"q8"``)."""
    if name not in ELEMENTS:
        raise CmpmInputError("element", name, "must be one of q4, q8")
    return ELEMENTS[name]


def gauss_1d(n: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre points and weights on [-1, 1] (n points)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def cell_points(n: int, placement: str = "gauss") -> tuple[FloatArray, FloatArray]:
    """n×n local point positions and weights in a cell.

    Parameters
    ----------
    n : int
        Points per direction.
    placement : {"gauss", "regular"}
        ``gauss``: Gauss-Legendre points (docs/algorithm.md, P17 §4.2).  ``regular``: centres of
        the n×n equal sub-cells (for n = 2 the quarter points ±½), each weight 4/n².

    Returns
    -------
    local : (n*n, 2) array
        (ξ, η) of the points, ξ running fastest.
    weight : (n*n,) array
        Weights summing to 4 (the reference-cell area).
    """
    if placement == "gauss":
        g, w = gauss_1d(n)
    elif placement == "regular":
        g = -1.0 + (2.0 * np.arange(n) + 1.0) / n
        w = np.full(n, 2.0 / n)
    else:
        raise CmpmInputError("placement", placement, "must be one of gauss, regular")
    xi, eta = np.meshgrid(g, g, indexing="xy")
    wx, wy = np.meshgrid(w, w, indexing="xy")
    return np.column_stack([xi.ravel(), eta.ravel()]), (wx * wy).ravel()
