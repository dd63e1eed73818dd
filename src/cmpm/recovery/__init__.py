"""Stress-recovery strategies, chosen by name from :data:`RECOVERIES`."""

from .base import RECOVERIES, Recovery, get_recovery
from .standard import StandardRecovery

__all__ = ["RECOVERIES", "Recovery", "StandardRecovery", "get_recovery"]
