"""Memory estimates checked before anything large is allocated.

A case that cannot fit is refused with the estimate instead of allocating gigabytes or
swapping for hours.  The estimate is

    bytes ≈ BASELINE + points · (BYTES_PER_POINT + BYTES_PER_SLOT · slots)
                     + nodes · couplings · BYTES_PER_COUPLING,

slots = functions per point (4 for Q4, 8 for Q8, 16 for GIMP, CPDI and B-splines) and
couplings = nodes each node couples to in the stiffness (9 for Q4, 21 for Q8, 49 for the
4×4-window bases): the sparse matrix, its reduced copy and the factorisation grow with the
couplings.  The constants are set a little above what ``benchmarks/scaling.py`` measured
(peak resident memory of a knon step with Pardiso: 2.4 GB at 10⁶ standard points and
2.5·10⁵ nodes, 8.7 GB with GIMP) and the Prandtl footing's 660 MB at 8.9·10⁴ points
(``benchmarks/footing_timing.py``, SuperLU).
"""

from __future__ import annotations

import os

from .errors import CmpmInputError

BASELINE = 300e6
BYTES_PER_POINT = 1_500
BYTES_PER_SLOT = 100
BYTES_PER_COUPLING = 700
#: the share of the machine's memory a run may plan to use
SHARE = 0.8
#: bases whose points use the 4×4 node window around their cell
WINDOW_BASES = ("gimp", "cpgimp", "cpdi", "cpdi2", "bspline")


def footprint(element: str = "q4", basis: str = "standard") -> tuple[int, int]:
    """(slots per point, couplings per node) of a grid element and basis."""
    if basis in WINDOW_BASES:
        return 16, 49
    return (8, 21) if element == "q8" else (4, 9)


def memory_available() -> float:
    """Physical memory of this machine [bytes]."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16e9


def estimate(points: int, nodes: int, element: str = "q4", basis: str = "standard") -> float:
    """Estimated peak bytes of a run with ``points`` material points and ``nodes`` grid
    nodes (see the module docstring)."""
    slots, couplings = footprint(element, basis)
    return (
        BASELINE
        + float(points) * (BYTES_PER_POINT + BYTES_PER_SLOT * slots)
        + float(nodes) * couplings * BYTES_PER_COUPLING
    )


def check_memory(
    points: int,
    nodes: int,
    field: str,
    value: object,
    advice: str,
    element: str = "q4",
    basis: str = "standard",
) -> None:
    """Raise :class:`CmpmInputError` on ``field`` when the estimate exceeds the share of
    this machine's memory."""
    need, have = estimate(points, nodes, element, basis), memory_available()
    if need > SHARE * have:
        raise CmpmInputError(
            field, value,
            f"gives ~{points:.3g} material points and {nodes:.3g} nodes, an estimated "
            f"{need / 1e9:.3g} GB, more than this machine's {have / 1e9:.3g} GB can hold: "
            f"{advice}",
        )  # fmt: skip
