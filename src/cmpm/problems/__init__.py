"""Benchmark problems with analytic solutions."""

from .cylinder import CylinderCase, CylinderRun, build_cylinder, run_cylinder

__all__ = ["CylinderCase", "CylinderRun", "build_cylinder", "run_cylinder"]
