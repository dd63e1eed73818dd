"""Constitutive models, chosen by name from :data:`MATERIALS`."""

from .base import MATERIALS, Material, MaterialSet, as_material_set, get_material
from .linear_elastic import LinearElastic
from .mohr_coulomb import DruckerPrager, MohrCoulomb, Tresca
from .von_mises import VonMises

__all__ = [
    "MATERIALS",
    "DruckerPrager",
    "LinearElastic",
    "Material",
    "MaterialSet",
    "MohrCoulomb",
    "Tresca",
    "VonMises",
    "as_material_set",
    "get_material",
]
