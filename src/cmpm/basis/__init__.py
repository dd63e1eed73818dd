"""Point-node interaction bases, chosen by name from :data:`BASES`."""

from .base import BASES, Basis, Interactions, get_basis
from .standard import StandardBasis

__all__ = ["BASES", "Basis", "Interactions", "StandardBasis", "get_basis"]
