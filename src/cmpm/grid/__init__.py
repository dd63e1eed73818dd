"""Background grids and reference elements."""

from .elements import ELEMENTS, ReferenceElement, cell_points, gauss_1d, get_element
from .structured import Location, PointsOutsideGridError, StructuredGrid

__all__ = [
    "ELEMENTS",
    "Location",
    "PointsOutsideGridError",
    "ReferenceElement",
    "StructuredGrid",
    "cell_points",
    "gauss_1d",
    "get_element",
]
