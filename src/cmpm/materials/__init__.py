"""Constitutive models, chosen by name from :data:`MATERIALS`."""

from .base import MATERIALS, Material, MaterialSet, as_material_set, get_material
from .linear_elastic import LinearElastic
from .von_mises import VonMises

__all__ = [
    "MATERIALS",
    "LinearElastic",
    "Material",
    "MaterialSet",
    "VonMises",
    "as_material_set",
    "get_material",
]
