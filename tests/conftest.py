import numpy as np
import pytest

RTOL_TIGHT = 1e-10  # exact-reproduction properties (round-off of a few hundred operations)
RTOL_FD = 1e-6  # central finite differences


@pytest.fixture
def rng():
    return np.random.default_rng(20170101)
