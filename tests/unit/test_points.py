"""Material points: copies are deep, corners not given stay derived."""

import numpy as np

from cmpm import MaterialPoints
from cmpm.points import domain_corners

FIELDS = ("position", "volume", "stress", "strain", "material", "mass", "domain", "corners")


def test_a_copy_shares_no_array_with_its_original():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(5, 2))
    p = MaterialPoints(
        x, np.ones(5), state={"kappa": np.zeros(5)}, domain=rng.normal(size=(5, 2, 2)),
        corners=rng.normal(size=(5, 4, 2)),
    )  # fmt: skip
    q = p.copy()
    for name in FIELDS:
        assert np.array_equal(getattr(p, name), getattr(q, name)), name
        assert not np.shares_memory(getattr(p, name), getattr(q, name)), name
    assert not np.shares_memory(p.state["kappa"], q.state["kappa"])


def test_corners_not_given_are_derived_from_the_current_domains():
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(4, 2))
    dom = rng.normal(size=(4, 2, 2)) * 0.1
    p = MaterialPoints(x, np.ones(4), domain=dom)
    assert p.corners.shape == (0, 4, 2)
    assert np.allclose(p.corner_positions(), domain_corners(x, dom))
    p.domain[:, 0, 1] = 0.05  # derived: they follow the domains as they are now
    assert np.allclose(p.corner_positions(), domain_corners(x, p.domain))
