"""What a run holds and gives back: the C heap's free memory (glibc only), its initial state."""

import platform
from pathlib import Path

import pytest

from cmpm import heap
from tests.conftest import column_problem

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"


def test_the_heap_is_trimmed_exactly_where_glibc_is():
    assert heap.trim() is GLIBC
    assert heap.trim() is GLIBC  # and again, on a heap with nothing left to give back


@pytest.mark.parametrize("memory", ["fast", "low"])
@pytest.mark.parametrize("stiffness", ["knon", "kconst"])
@pytest.mark.parametrize("solution", ["paper", "newton"])
def test_a_run_gives_its_freed_memory_back_at_its_end_knon_before_each_step(
    monkeypatch, memory, stiffness, solution
):
    """Every run trims once at its end (finished or abandoned); a re-assembled stiffness
    (knon) trims before each step's assembly; ``memory = "low"`` also before each paper
    step's solve and when a knon step's factor is released after it; a kconst run in
    the default mode keeps its heap between steps."""
    from cmpm import Settings
    from cmpm.solver.quasistatic import steps

    calls: list[str] = []
    monkeypatch.setattr(heap, "trim", lambda: calls.append("trim") or True)
    settings = Settings(stiffness=stiffness, solver="superlu", memory=memory, solution=solution)
    low = memory == "low"
    knon = stiffness == "knon"
    # per step: knon's before the assembly; low's before a paper solve and at the release
    per_step = int(knon) + int(low and solution == "paper") + int(low and knon)
    out = [r.step for r, _ in steps(column_problem(3), settings)]
    assert out == [1, 2, 3]
    assert calls == ["trim"] * (3 * per_step + 1)
    calls.clear()
    gen = steps(column_problem(3), settings)
    next(gen)
    gen.close()  # a run abandoned after its first step gives the memory back too
    assert calls == ["trim"] * (per_step + 1)


def test_a_run_does_not_hold_its_initial_state_while_it_steps():
    import gc

    from cmpm import Settings
    from cmpm.solver.quasistatic import RunState, steps

    gen = steps(column_problem(3), Settings(stiffness="knon", solver="superlu"))
    next(gen)
    next(gen)
    gc.collect()
    # the initial points (stresses, positions: 0.1 GB at 10⁶ points) are the run's to drop
    alive = [o for o in gc.get_objects() if isinstance(o, RunState) and o.step == 0]
    assert alive == []
    gen.close()


def test_a_run_abandoned_until_the_interpreter_exits_ends_quietly(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "abandon.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parents[2])!r})\n"
        "from tests.conftest import column_problem\n"
        "from cmpm import Settings\n"
        "from cmpm.solver.quasistatic import steps\n"
        "gen = steps(column_problem(3), Settings(stiffness='knon', solver='superlu'))\n"
        "next(gen)\n"  # left open: its finally runs as the interpreter shuts down
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "Exception ignored" not in out.stderr and "Traceback" not in out.stderr
