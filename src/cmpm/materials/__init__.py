"""Constitutive models, chosen by name from :data:`MATERIALS`."""

from .base import MATERIALS, Material, get_material
from .linear_elastic import LinearElastic

__all__ = ["MATERIALS", "LinearElastic", "Material", "get_material"]
