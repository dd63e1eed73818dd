"""Case files in TOML: schema, validation with useful messages, and the Problem they build.

A case file has the sections ``[analysis]``, ``[grid]``, ``[[materials]]``, ``[[bodies]]``,
``[[boundary]]``, ``[[loads]]``, ``[method]``, ``[solver]``, ``[output]`` and optionally
``[analytic]`` (see ``docs/case-files.md`` and ``examples/``).  Validation happens before
any computation or output: an unknown key gets a did-you-mean suggestion, a wrong type or
value names the key path (``loads[1].pressure``), the value and what is allowed, and
inconsistent cases (a body outside the grid, a load on a side that does not exist, an
unknown material) are caught.  :func:`resolve` returns the case with every default filled
in; it is written next to the results.
"""

from .build import body_box, boundary_nodes, build_grid, build_problem, settings, surface_points
from .checks import ConfigError
from .schema import COMPONENTS, MATERIAL_BASE, SIDES, STRENGTH_REDUCTION, stage_tables
from .validate import editable, estimate_memory, load, loads, resolve, time_step_unused
from .writer import dumps

__all__ = [
    "COMPONENTS",
    "MATERIAL_BASE",
    "SIDES",
    "STRENGTH_REDUCTION",
    "ConfigError",
    "body_box",
    "boundary_nodes",
    "build_grid",
    "build_problem",
    "dumps",
    "editable",
    "estimate_memory",
    "load",
    "loads",
    "resolve",
    "settings",
    "stage_tables",
    "surface_points",
    "time_step_unused",
]
