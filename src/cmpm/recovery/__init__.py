"""Stress-recovery strategies, chosen by name from :data:`RECOVERIES`."""

from .base import RECOVERIES, Recovery, get_recovery
from .composite import CompositeRecovery
from .double_mapping import DoubleMapping, DoubleMappingComposite
from .standard import StandardRecovery

__all__ = [
    "RECOVERIES",
    "CompositeRecovery",
    "DoubleMapping",
    "DoubleMappingComposite",
    "Recovery",
    "StandardRecovery",
    "get_recovery",
]
