"""Memory estimates checked before anything large is allocated.

A case that cannot fit is refused with the estimate instead of allocating gigabytes or
swapping for hours.  The per-item figures are rough resident sizes of a Newton run (point
state, interactions with up to 16 nodes, strain operators, the sparse tangent and its
factorisation), measured on the Prandtl footing: 660 MB at 8.9·10⁴ points and 4.5·10⁴
nodes (``benchmarks/footing_timing.py``).
"""

from __future__ import annotations

import os

from .errors import CmpmInputError

BYTES_PER_POINT = 4_000
BYTES_PER_NODE = 20_000
#: the share of the machine's memory a run may plan to use
SHARE = 0.8


def memory_available() -> float:
    """Physical memory of this machine [bytes]."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 16e9


def estimate(points: int, nodes: int) -> float:
    """Estimated bytes of a run with ``points`` material points and ``nodes`` grid nodes."""
    return float(points) * BYTES_PER_POINT + float(nodes) * BYTES_PER_NODE


def check_memory(points: int, nodes: int, field: str, value: object, advice: str) -> None:
    """Raise :class:`CmpmInputError` on ``field`` when the estimate exceeds the share of
    this machine's memory."""
    need, have = estimate(points, nodes), memory_available()
    if need > SHARE * have:
        raise CmpmInputError(
            field, value,
            f"gives ~{points:.3g} material points and {nodes:.3g} nodes, an estimated "
            f"{need / 1e9:.3g} GB, more than this machine's {have / 1e9:.3g} GB can hold: "
            f"{advice}",
        )  # fmt: skip
