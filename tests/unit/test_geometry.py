"""Polygon bodies: exact cut-cell areas, point generation, and the refusals."""

import numpy as np
import pytest

from cmpm import CmpmInputError, MaterialPoints, StructuredGrid, get_kinematics
from cmpm.geometry import contains, rectangle_integrals, signed_area, validate_polygon

SLOPE = [[0.0, 0.0], [10.0, 0.0], [10.0, 2.0], [6.0, 2.0], [2.0, 4.0], [0.0, 4.0]]
L_SHAPE = [[1.0, 0.5], [6.0, 0.5], [6.0, 1.7], [2.3, 1.7], [2.3, 4.1], [1.0, 4.1]]
TRIANGLE = [[0.3, 0.2], [7.7, 1.1], [2.9, 4.6]]


def _clip(poly, x0, x1, y0, y1):
    """Sutherland-Hodgman clip of a polygon by a rectangle (the test's own reference)."""

    def cut(pts, inside, cross):
        out = []
        for k in range(len(pts)):
            p, q = pts[k - 1], pts[k]
            if inside(q):
                if not inside(p):
                    out.append(cross(p, q))
                out.append(q)
            elif inside(p):
                out.append(cross(p, q))
        return out

    def at_x(c):
        return lambda p, q: (c, p[1] + (q[1] - p[1]) * (c - p[0]) / (q[0] - p[0]))

    def at_y(c):
        return lambda p, q: (p[0] + (q[0] - p[0]) * (c - p[1]) / (q[1] - p[1]), c)

    pts = [tuple(v) for v in poly]
    sides = [(lambda p: p[0] >= x0, at_x(x0)), (lambda p: p[0] <= x1, at_x(x1)),
             (lambda p: p[1] >= y0, at_y(y0)), (lambda p: p[1] <= y1, at_y(y1))]  # fmt: skip
    for inside, cross in sides:
        pts = cut(pts, inside, cross) if pts else pts
    if len(pts) < 3:
        return 0.0, 0.0, 0.0
    P = np.array(pts)
    x, y = P[:, 0], P[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum()
    return a, ((x + xn) * cr).sum() / 6.0, ((y + yn) * cr).sum() / 6.0


@pytest.mark.parametrize("poly", [SLOPE, TRIANGLE])  # convex rectangles clip convexly
def test_rectangle_integrals_equal_the_clipped_polygon(poly):
    V = validate_polygon(poly)
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-1, 10, 300)
    y0 = rng.uniform(-1, 5, 300)
    x1, y1 = x0 + rng.uniform(0.01, 3, 300), y0 + rng.uniform(0.01, 3, 300)
    a, mx, my = rectangle_integrals(V, x0, x1, y0, y1)
    for k in range(300):
        ra, rmx, rmy = _clip(V, x0[k], x1[k], y0[k], y1[k])
        assert abs(a[k] - ra) < 1e-12 * 40 and abs(mx[k] - rmx) < 1e-11 * 400
        assert abs(my[k] - rmy) < 1e-11 * 400
    whole = rectangle_integrals(V, np.array([-5.0]), np.array([20.0]), np.array([-5.0]),
                                np.array([20.0]))  # fmt: skip
    assert abs(whole[0][0] - signed_area(V)) < 1e-12 * signed_area(V)


@pytest.mark.parametrize("poly", [SLOPE, L_SHAPE, TRIANGLE])
@pytest.mark.parametrize("per_cell", [1, 2, 3])
@pytest.mark.parametrize("placement", ["gauss", "regular"])
def test_polygon_bodies_hold_exactly_the_polygon_area(poly, per_cell, placement):
    g = StructuredGrid.rectangle(0.0, 10.0, 0.0, 5.0, 17, 9, "q4")  # cells cut everywhere
    kin = get_kinematics("plane_strain")
    V = np.array(poly)
    p = MaterialPoints.fill_polygon(g, kin, V, per_cell, placement, density=2.0)
    assert abs(p.volume.sum() - signed_area(V)) <= 1e-12 * signed_area(V)
    assert np.allclose(p.mass, 2.0 * p.volume) and np.all(p.volume > 0)
    # points inside the outline, except a sliver's point (at its piece's centroid)
    outside = ~contains(V, p.position)
    assert outside.mean() < 0.02
    # cells wholly inside keep the volumes of the rectangular fill
    ref = MaterialPoints.fill(g, kin, per_cell=per_cell, placement=placement)
    loc = g.locate(ref.position).cell
    h = g.cell_size(np.arange(g.n_cells))
    a, _, _ = rectangle_integrals(V, g.xs[np.arange(g.n_cells) % g.nx],
                                  g.xs[np.arange(g.n_cells) % g.nx + 1],
                                  g.ys[np.arange(g.n_cells) // g.nx],
                                  g.ys[np.arange(g.n_cells) // g.nx + 1])  # fmt: skip
    whole = np.abs(a - h[:, 0] * h[:, 1]) < 1e-12
    mine = np.isin(loc, np.flatnonzero(whole))
    got = np.isin(g.locate(p.position).cell, np.flatnonzero(whole))
    assert np.allclose(np.sort(p.volume[got]), np.sort(ref.volume[mine]))
    # in cut cells the domains' areas are the points' areas (GIMP, CPDI); whole cells
    # keep the sub-cell domains of the rectangular fill
    dom_area = 4 * np.abs(np.linalg.det(p.domain))
    assert np.allclose(dom_area[~got], p.volume[~got], rtol=1e-12)
    assert np.allclose(np.sort(dom_area[got]), np.sort(4 * np.abs(np.linalg.det(ref.domain[mine]))))


def test_a_rectangle_as_a_polygon_gives_the_region_fill():
    g = StructuredGrid.rectangle(0.0, 4.0, 0.0, 2.0, 8, 4, "q8")
    kin = get_kinematics("axisymmetric")
    a = MaterialPoints.fill(g, kin, region=(0.0, 4.0, 0.0, 1.0))
    b = MaterialPoints.fill_polygon(g, kin, [[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]])
    assert np.allclose(a.position, b.position) and np.allclose(a.volume, b.volume)


@pytest.mark.parametrize(
    ("poly", "message"),
    [([[0, 0], [1, 0]], "three"),
     ([[0, 0], [0, 1], [1, 1], [1, 0]], "counter-clockwise"),
     ([[0, 0], [2, 2], [2, 0], [0, 2]], "simple"),
     ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeated"),
     ([[0, 0], [1, float("nan")], [0, 1]], "finite"),
     ([[0, 0], [20, 0], [0, 1]], "inside the grid")],
)  # fmt: skip
def test_bad_outlines_are_refused_with_the_reason(poly, message):
    g = StructuredGrid.rectangle(0.0, 10.0, 0.0, 5.0, 10, 5, "q4")
    with pytest.raises(CmpmInputError, match=message):
        MaterialPoints.fill_polygon(g, get_kinematics("plane_strain"), poly)


@pytest.mark.parametrize("cells", [(190, 71), (400, 150), (97, 31)])
def test_an_outline_through_grid_nodes_leaves_no_stray_points(cells):
    """The Griffiths-Lane outline on fine grids: its edges pass through grid nodes, where
    the cut pieces' areas are round-off of polygon-sized integrals; no such noise may
    become a point (before: points at (-8, 0) outside the grid), the volumes still sum to
    the polygon's area, and every point lies in the cell it was generated for."""
    V = np.array([[0.0, 0.0], [32.0, 0.0], [12.0, 10.0], [0.0, 10.0]])
    g = StructuredGrid.rectangle(0.0, 40.0, 0.0, 15.0, *cells, "q4")
    p = MaterialPoints.fill_polygon(g, get_kinematics("plane_strain"), V)
    assert abs(p.volume.sum() - signed_area(V)) < 1e-11 * signed_area(V)
    assert np.all(p.position >= 0.0) and np.all(p.position <= [32.0, 10.0])
    inside = contains(V, p.position)
    assert inside.mean() > 0.99  # only sliver points may sit just outside
    near = np.abs(p.position[~inside, 1] - (10.0 - (p.position[~inside, 0] - 12.0) / 2.0))
    assert np.all(near < max(40.0 / cells[0], 15.0 / cells[1]))  # and then at the slope
