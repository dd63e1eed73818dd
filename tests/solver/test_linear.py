"""The linear-solver layer: an automatically chosen solver that fails falls back."""

import logging

import numpy as np
import scipy.sparse as sp

import cmpm.solver.linear as linear
from cmpm.solver.linear import Factorization, factorize


def _spd(n=40, seed=0):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.1, random_state=rng)
    return sp.csr_matrix(A @ A.T + n * sp.eye(n)), rng.normal(size=n)


def test_a_failing_automatic_choice_falls_back_to_superlu_once_logged(caplog):
    K, f = _spd()
    stalls = lambda rhs: np.zeros_like(rhs)  # noqa: E731 - an iterative solve that stalls
    linear._WARNED.clear()
    fac = Factorization(K, "pyamg", True, stalls, fallback=True)
    with caplog.at_level(logging.WARNING):
        u, res = fac.solve(f)
        fac.solve(2 * f)
    assert res < 1e-12 and np.allclose(K @ u, f) and fac.name == "superlu"
    assert caplog.text.count("chosen by auto") == 1  # said once
    explicit = Factorization(K, "pyamg", True, stalls, fallback=False)
    _, res = explicit.solve(f)  # a solver the user named is not replaced silently
    assert res > 0.5 and explicit.name == "pyamg"


def test_auto_solves_to_the_reference_and_marks_its_choice_replaceable():
    K, f = _spd(seed=1)
    ref = factorize(K, "superlu").solve(f)[0]
    fac = factorize(K, "auto")
    u, res = fac.solve(f)
    assert res < 1e-8 and np.allclose(u, ref, rtol=1e-8, atol=1e-10)
    assert fac._fallback or fac.name == "superlu"
