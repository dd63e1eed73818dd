"""The bundled OpenBLAS runs on one thread while a step runs, and is given back after."""

import numpy as np
import pytest

from cmpm import (
    LinearElastic,
    MaterialPoints,
    PrescribedDisplacement,
    Problem,
    Settings,
    StructuredGrid,
    get_kinematics,
    run,
    threads,
)

threadpoolctl = pytest.importorskip("threadpoolctl")


def _bundled() -> list[int]:
    """Thread counts of the numpy/scipy wheels' OpenBLAS libraries."""
    return [
        i["num_threads"]
        for i in threadpoolctl.threadpool_info()
        if i.get("prefix") == threads.BUNDLED_BLAS
    ]


@pytest.fixture
def two_threads(monkeypatch):
    """Two BLAS threads to start from (this machine may have one core)."""
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    if not _bundled():
        pytest.skip("numpy does not use the wheels' OpenBLAS here")
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        yield


def test_vector_blas_limits_the_bundled_blas_and_restores_it(two_threads):
    before = _bundled()
    assert max(before) == 2
    with threads.vector_blas():
        assert _bundled() == [1] * len(before)
    assert _bundled() == before


def test_a_block_outside_the_main_thread_changes_nothing(two_threads):
    """OpenBLAS takes a larger thread count only from the thread that made its pool, so
    a limit set in another thread could not be given back: none is set there."""
    import threading

    seen = {}

    def other():
        with threads.vector_blas():
            seen["inside"] = _bundled()

    t = threading.Thread(target=other)
    t.start()
    t.join(10)
    assert max(seen["inside"]) == 2 and max(_bundled()) == 2


def test_vector_blas_leaves_a_users_setting_alone(two_threads, monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with threads.vector_blas():
        assert max(_bundled()) == 2


def test_vector_blas_is_a_no_op_without_threadpoolctl(two_threads, monkeypatch):
    monkeypatch.setitem(threads._cache, "blas", None)  # as when the import failed
    with threads.vector_blas():
        assert max(_bundled()) == 2


def test_a_step_runs_on_one_blas_thread(two_threads, monkeypatch):
    import cmpm.solver.quasistatic as qs

    seen = []

    def spy(real):
        def step(*args, **kw):
            seen.append(_bundled())
            return real(*args, **kw)

        return step

    for name in ("paper_step", "newton_step"):
        monkeypatch.setattr(qs, name, spy(getattr(qs, name)))
    kin = get_kinematics("plane_strain")
    grid = StructuredGrid.rectangle(0.0, 1.0, 0.0, 2.0, 1, 2, "q4")
    pts = MaterialPoints.fill(grid, kin, density=2.0)
    bcs = [PrescribedDisplacement(grid.nodes_on("bottom"), d) for d in (0, 1)]
    prob = Problem(grid, pts, kin, LinearElastic(1e4, 0.2), bcs, gravity=[0.0, -10.0],
                   n_steps=2)  # fmt: skip
    res = run(prob, Settings("knon"))
    assert len(seen) == 2 and all(s == [1] * len(s) for s in seen)
    assert max(_bundled()) == 2  # given back
    assert np.all(np.isfinite(res.points.stress))
