"""Stress-recovery strategies, chosen by name from :data:`RECOVERIES`."""

from .base import RECOVERIES, Recovery, get_recovery
from .composite import CompositeRecovery
from .standard import StandardRecovery

__all__ = ["RECOVERIES", "CompositeRecovery", "Recovery", "StandardRecovery", "get_recovery"]
