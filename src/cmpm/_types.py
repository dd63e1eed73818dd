"""Array type aliases and the shape glossary used in every docstring.

Shape glossary
--------------
n_mp     number of material points
n_node   number of grid nodes
n_cell   number of grid cells
n_en     nodes per element (4 for Q4, 8 for Q8)
n_int    interaction slots per point (padded; n_en for the standard basis)
n_dof    2 * n_node (DOF ``2*i`` is x or r, ``2*i+1`` is y or z)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
