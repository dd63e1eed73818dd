"""Polygons: validation, point-in-polygon, and exact areas and first moments of the
intersection of a polygon with axis-aligned rectangles (bodies of any shape).

For a simple counter-clockwise polygon P and the quadrant Q(a, b) = {x ≤ a, y ≤ b},
Green's theorem gives

    |P ∩ Q|    = ∮_∂P min(x, a) H(b − y) dy,
    ∫_{P∩Q} x  = ∮_∂P ½ min(x, a)² H(b − y) dy,
    ∫_{P∩Q} y  = ∮_∂P y min(x, a) H(b − y) dy,

(H the unit step).  On each edge the integrand is a polynomial of degree ≤ 2 in the edge
parameter between the points where the edge crosses x = a or y = b, so two-point Gauss
quadrature on those pieces is exact.  A rectangle [x0, x1] × [y0, y1] follows by
inclusion–exclusion of its four corner quadrants.  Everything is vectorised over the
rectangles; the loop is over nothing but the three pieces of an edge.
"""

from __future__ import annotations

import numpy as np

from ._types import BoolArray, FloatArray
from .errors import CmpmInputError

_G = 0.5 * np.array([1.0 - 1.0 / np.sqrt(3.0), 1.0 + 1.0 / np.sqrt(3.0)])
_CHUNK = 1 << 14  # rectangles (quadrants) per block: bounds the (edges, block, 3, 2) arrays


def signed_area(vertices: FloatArray) -> float:
    """Shoelace area (positive for counter-clockwise vertices (m, 2))."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def validate_polygon(vertices: object, field: str = "polygon") -> FloatArray:
    """(m, 2) float vertices of a simple counter-clockwise polygon, or CmpmInputError
    naming ``field``: at least three finite vertices, no repeated consecutive vertex,
    positive area (counter-clockwise), no two non-adjacent edges that touch or cross."""
    try:
        V = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise CmpmInputError(field, vertices, "must be a list of [x, y] vertices") from None
    if V.ndim != 2 or V.shape[1] != 2 or V.shape[0] < 3:
        raise CmpmInputError(field, vertices, "must be at least three [x, y] vertices")
    if not np.all(np.isfinite(V)):
        raise CmpmInputError(field, vertices, "vertices must be finite numbers")
    if np.allclose(V[0], V[-1]) and V.shape[0] > 3:
        V = V[:-1]  # a closing vertex repeating the first is dropped
    E = np.roll(V, -1, axis=0) - V
    scale = float(np.abs(V).max()) or 1.0
    if np.any(np.hypot(E[:, 0], E[:, 1]) <= 1e-12 * scale):
        raise CmpmInputError(field, vertices, "has repeated consecutive vertices")
    m = V.shape[0]
    for i in range(m):  # the few edges of a body outline, not points
        j = np.arange(i + 2, m if i else m - 1)
        if j.size and np.any(_segments_meet(V[i], V[(i + 1) % m], V[j], V[(j + 1) % m])):
            raise CmpmInputError(field, vertices, "must be a simple polygon (edges cross)")
    area = signed_area(V)
    if area <= 1e-12 * scale**2:
        raise CmpmInputError(
            field, vertices,
            "must list its vertices counter-clockwise (its signed area is "
            f"{area:.6g}; reverse the order) and enclose an area",
        )  # fmt: skip
    return V


def _segments_meet(p: FloatArray, q: FloatArray, r: FloatArray, s: FloatArray) -> BoolArray:
    """Whether segment pq meets each segment r_k s_k (closed segments)."""

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            c[..., 0] - a[..., 0]
        )

    d1, d2 = orient(r, s, p), orient(r, s, q)
    d3, d4 = orient(p, q, r), orient(p, q, s)
    cross = (d1 * d2 < 0) & (d3 * d4 < 0)

    def on(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> BoolArray:
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        return (d == 0) & np.all((c >= lo) & (c <= hi), axis=-1)

    touch = on(r, s, p, d1) | on(r, s, q, d2) | on(p, q, r, d3) | on(p, q, s, d4)
    return np.asarray(cross | touch)


def contains(vertices: FloatArray, x: FloatArray) -> BoolArray:
    """(n,) whether points x (n, 2) lie inside the polygon (crossing number; a point on
    an edge may go either way)."""
    V = vertices
    inside = np.zeros(x.shape[0], dtype=bool)
    px, py = x[:, 0], x[:, 1]
    for i in range(V.shape[0]):  # the polygon's edges, vectorised over the points
        (x0, y0), (x1, y1) = V[i], V[(i + 1) % V.shape[0]]
        straddle = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= straddle & (px < xc)
    return inside


def quadrant_integrals(
    vertices: FloatArray, a: FloatArray, b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(|P ∩ Q|, ∫ x, ∫ y) over P ∩ {x ≤ a_k, y ≤ b_k} for quadrant corners (k,)."""
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    out = np.zeros((3, a.size))
    P0 = vertices
    P1 = np.roll(vertices, -1, axis=0)
    x0, y0 = P0[:, 0:1], P0[:, 1:2]  # (m, 1)
    dx, dy = P1[:, 0:1] - x0, P1[:, 1:2] - y0
    for s in range(0, a.size, _CHUNK):
        aa, bb = a[None, s : s + _CHUNK], b[None, s : s + _CHUNK]  # (1, q)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = np.where(dx != 0, (aa - x0) / dx, 0.0)
            tb = np.where(dy != 0, (bb - y0) / dy, 0.0)
        t = np.sort(
            np.stack(
                [np.zeros_like(ta), np.clip(ta, 0, 1), np.clip(tb, 0, 1), np.ones_like(ta)], axis=-1
            ),
            axis=-1,
        )  # (m, q, 4) fmt: skip
        lo, hi = t[..., :-1], t[..., 1:]  # (m, q, 3) pieces
        tt = lo[..., None] + (hi - lo)[..., None] * _G  # (m, q, 3, 2) Gauss points
        w = 0.5 * (hi - lo)[..., None]
        X = x0[..., None, None] + tt * dx[..., None, None]
        Y = y0[..., None, None] + tt * dy[..., None, None]
        H = bb[..., None, None] >= Y
        mx = np.minimum(X, aa[..., None, None])
        wd = np.where(H, w * dy[..., None, None], 0.0)
        out[0, s : s + _CHUNK] = np.sum(mx * wd, axis=(0, 2, 3))
        out[1, s : s + _CHUNK] = np.sum(0.5 * mx * mx * wd, axis=(0, 2, 3))
        out[2, s : s + _CHUNK] = np.sum(Y * mx * wd, axis=(0, 2, 3))
    return out[0], out[1], out[2]


def rectangle_integrals(
    vertices: FloatArray, x0: FloatArray, x1: FloatArray, y0: FloatArray, y1: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(area, ∫ x, ∫ y) of P ∩ [x0, x1] × [y0, y1] for rectangles given by (k,) arrays."""
    a = np.concatenate([x1, x0, x1, x0])
    b = np.concatenate([y1, y1, y0, y0])
    k = np.asarray(x0).size
    q = np.stack(quadrant_integrals(vertices, a, b))  # (3, 4k)
    r = q[:, :k] - q[:, k : 2 * k] - q[:, 2 * k : 3 * k] + q[:, 3 * k :]
    return r[0], r[1], r[2]
