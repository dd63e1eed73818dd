"""cmpm: quasi-static implicit MPM with composite (CMPM) stress recovery.

Quick start (the paper's thick-walled cylinder, one step, against Lamé):

>>> from cmpm import CylinderCase, run_cylinder
>>> run = run_cylinder(CylinderCase(steps=1))
>>> run.errors[0].rms < 0.05
True
"""

from importlib.metadata import PackageNotFoundError, version

from .analytic.lame import LameCylinder
from .basis import BASES, Interactions, get_basis
from .constraints import PrescribedDisplacement, SurfaceDisplacement
from .errors import CmpmInputError, SolverError
from .grid import StructuredGrid
from .kinematics import Kinematics, get_kinematics
from .loads import NodalLoad, SurfaceTraction
from .materials import (
    DruckerPrager,
    LinearElastic,
    MaterialSet,
    MohrCoulomb,
    Tresca,
    VonMises,
    get_material,
)
from .points import MaterialPoints
from .problem import GeostaticStress, Problem, Settings, Stage
from .problems.cylinder import CylinderCase, CylinderRun, run_cylinder
from .recovery import RECOVERIES, get_recovery
from .solver.quasistatic import Result, RunState, StepResult, run, steps

try:
    __version__ = version("cmpm")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = [
    "BASES",
    "RECOVERIES",
    "CmpmInputError",
    "CylinderCase",
    "CylinderRun",
    "DruckerPrager",
    "GeostaticStress",
    "Interactions",
    "Kinematics",
    "LameCylinder",
    "LinearElastic",
    "MaterialPoints",
    "MaterialSet",
    "MohrCoulomb",
    "NodalLoad",
    "PrescribedDisplacement",
    "Problem",
    "Result",
    "RunState",
    "Settings",
    "SolverError",
    "Stage",
    "StepResult",
    "StructuredGrid",
    "SurfaceDisplacement",
    "SurfaceTraction",
    "Tresca",
    "VonMises",
    "__version__",
    "get_basis",
    "get_kinematics",
    "get_material",
    "get_recovery",
    "run",
    "run_cylinder",
    "steps",
]
