"""Point-node interaction bases, chosen by name from :data:`BASES`."""

from .base import BASES, Basis, Interactions, get_basis
from .bspline import BSpline
from .cpdi import CPDI, CPDI2
from .gimp import GIMP
from .standard import StandardBasis

__all__ = [
    "BASES",
    "CPDI",
    "CPDI2",
    "GIMP",
    "BSpline",
    "Basis",
    "Interactions",
    "StandardBasis",
    "get_basis",
]
