import numpy as np
import pytest

RTOL_TIGHT = 1e-10  # exact-reproduction properties (round-off of a few hundred operations)
RTOL_FD = 1e-6  # central finite differences


@pytest.fixture
def rng():
    return np.random.default_rng(20170101)


def fd_tangent(material, stress, dstrain, state, h=1e-7):
    """Central-difference derivative (n, 4, 4) of a material's stress update w.r.t. Δε."""
    D = np.zeros((stress.shape[0], 4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        plus = material.update(stress, dstrain + e, state)[0]
        minus = material.update(stress, dstrain - e, state)[0]
        D[:, :, j] = (plus - minus) / (2 * h)
    return D
