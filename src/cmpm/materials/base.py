"""Material protocol, registry, and the material set that dispatches by material id.

A material maps the committed stress and state of a set of points and a strain increment
to the new stress, the new state and the algorithmic tangent, in one pure call,
vectorised over points.  It never knows the analysis type: stresses and strains use the
4-slot order of :mod:`cmpm.voigt` (engineering shear strain, tension positive).

Every Newton iteration calls ``update`` again from the *committed* state with the step's
total strain increment, so a material never needs to undo anything.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from .._types import FloatArray, IntArray
from ..errors import CmpmInputError
from ..registry import Registry
from .viscous import duvaut_lions


class Material(Protocol):
    """What the solver needs from a constitutive model."""

    @property
    def name(self) -> str:
        """Registry name."""
        ...

    @property
    def symmetric_tangent(self) -> bool:
        """Whether the algorithmic tangent is symmetric (associated flow, elasticity)."""
        ...

    @property
    def linear(self) -> bool:
        """Whether the response is linear elastic (Δσ = D Δε for every increment)."""
        ...

    def elastic_tangent(self) -> FloatArray:
        """The (4, 4) elastic matrix D_e [kPa]."""
        ...

    def initial_state(self, n: int) -> dict[str, FloatArray]:
        """History variables of ``n`` virgin points: name -> (n, ...) arrays."""
        ...

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray]
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
        """(σ_n (n, 4), Δε (n, 4), state_n) -> (σ (n, 4), state, D_alg) [kPa].

        Pure: the inputs are not modified.  D_alg = ∂σ/∂Δε, the algorithmic (consistent)
        tangent of the update, (n, 4, 4) or (4, 4) when shared by every point.
        """
        ...


MATERIALS: Registry[Any] = Registry("material type")


def get_material(name: str, **params: object) -> Material:
    """Build a material by registry name with its parameters (validated)."""
    mat: Material = MATERIALS.get(name, **params)
    return mat


class MaterialSet:
    """Several materials in one problem, dispatched by each point's material id.

    Point ``p`` uses ``materials[points.material[p]]``.  State variables are full-length
    (n_mp, ...) arrays keyed by name; each material reads and writes only the rows of its
    own points (other rows keep their initial value), so two materials of one type share
    columns in the output.  Two materials declaring one name with different shapes are
    refused.

    Parameters
    ----------
    materials : the materials, in material-id order.
    """

    def __init__(self, materials: Sequence[Material]) -> None:
        if len(materials) == 0:
            raise CmpmInputError("materials", "[]", "give at least one material")
        self.materials = list(materials)
        shapes: dict[str, tuple[tuple[int, ...], int]] = {}
        for i, m in enumerate(self.materials):
            for key, v in m.initial_state(1).items():
                shape = np.asarray(v).shape[1:]
                if key in shapes and shapes[key][0] != shape:
                    raise CmpmInputError(
                        f"materials[{i}] state {key!r}",
                        shape,
                        f"materials[{shapes[key][1]}] declares it with shape {shapes[key][0]}",
                    )
                shapes.setdefault(key, (shape, i))

    def __len__(self) -> int:
        return len(self.materials)

    @property
    def linear(self) -> bool:
        """Whether every material is linear elastic."""
        return all(m.linear for m in self.materials)

    @property
    def symmetric_tangent(self) -> bool:
        """Whether every material has a symmetric tangent."""
        return all(m.symmetric_tangent for m in self.materials)

    def check_ids(self, ids: IntArray) -> None:
        """Refuse material ids outside 0 .. len - 1."""
        ids = np.asarray(ids)
        bad = np.flatnonzero((ids < 0) | (ids >= len(self.materials)))
        if bad.size:
            raise CmpmInputError(
                "material point material id",
                int(ids[bad[0]]),
                f"must be 0..{len(self.materials) - 1} ({bad.size} point(s), first #{bad[0]})",
            )

    def elastic_tangents(self, ids: IntArray) -> FloatArray:
        """Per-point elastic matrices (n, 4, 4), or (4, 4) when there is one material."""
        if len(self.materials) == 1:
            return self.materials[0].elastic_tangent()
        table = np.stack([m.elastic_tangent() for m in self.materials])
        return table[np.asarray(ids)]

    def initial_state(self, ids: IntArray) -> dict[str, FloatArray]:
        """Full-length virgin state of points with material ``ids`` (n,)."""
        ids = np.asarray(ids)
        out: dict[str, FloatArray] = {}
        for i, m in enumerate(self.materials):
            sel = np.flatnonzero(ids == i)
            for key, v in m.initial_state(sel.size).items():
                v = np.asarray(v, float)
                if key not in out:
                    out[key] = np.zeros((ids.size, *v.shape[1:]))
                out[key][sel] = v
        return out

    def complete_state(self, ids: IntArray, state: dict[str, FloatArray]) -> dict[str, FloatArray]:
        """``state`` with every variable the materials need (missing ones: virgin values)."""
        full = self.initial_state(ids)
        full.update(state)
        return full

    @property
    def viscous(self) -> list[int]:
        """Indices of the materials with a relaxation time (rate-dependent)."""
        return [i for i, m in enumerate(self.materials) if relaxation_time(m) is not None]

    def update(
        self, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray],
        ids: IntArray, dt: float | None = None,
    ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:  # fmt: skip
        """The :meth:`Material.update` of every point's own material.

        ``dt`` [s]: the duration of the increment, which a material with a relaxation time
        needs (:mod:`cmpm.materials.viscous`); refused as missing for such a material.
        D_alg is (n, 4, 4), or (4, 4) when one material gives one shared tangent.
        """
        if len(self.materials) == 1:
            sig, st, D = _own_update(self.materials[0], stress, dstrain, state, dt)
            return sig, {**state, **st}, np.asarray(D, float)
        n = stress.shape[0]
        sig = np.empty_like(stress)
        D = np.empty((n, 4, 4))
        new = {k: v.copy() for k, v in state.items()}
        ids = np.asarray(ids)
        for i, m in enumerate(self.materials):  # loop over materials, not points
            sel = np.flatnonzero(ids == i)
            if sel.size == 0:
                continue
            own = set(m.initial_state(0))
            if getattr(m, "point_strength", False):
                own.add(STRENGTH)
            if getattr(m, "point_friction", False):
                own.add(FRICTION)
            mine = {k: v[sel] for k, v in state.items() if k in own}
            s_i, st_i, D_i = _own_update(m, stress[sel], dstrain[sel], mine, dt)
            sig[sel] = s_i
            D[sel] = _per_point(D_i, sel.size)
            for k, v in st_i.items():
                new[k][sel] = v
        return sig, new, D


def relaxation_time(material: Material) -> float | None:
    """τ [s] of a viscoplastic material, None for a rate-independent one."""
    tau = getattr(material, "relaxation_time", None)
    return None if tau is None else float(tau)


def _own_update(
    m: Material, stress: FloatArray, dstrain: FloatArray, state: dict[str, FloatArray],
    dt: float | None,
) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:  # fmt: skip
    """``m.update``, made viscoplastic over ``dt`` when ``m`` has a relaxation time."""
    out = m.update(stress, dstrain, state)
    tau = relaxation_time(m)
    if tau is None:
        return out
    if dt is None or not dt > 0.0:
        raise CmpmInputError(
            "time_step", dt,
            f"material {m.name!r} has relaxation_time = {tau:g} s: its update needs the "
            "duration of each step (a number > 0 [s])",
        )  # fmt: skip
    full = {**m.initial_state(stress.shape[0]), **state}  # an absent variable is virgin
    return duvaut_lions(m.elastic_tangent(), stress, dstrain, full, out, dt / tau)


#: the state variable of a point's own strength: the ratio of its strength (su, c, σ_y)
#: to its material's (a random field; 1 where absent)
STRENGTH = "strength"
#: the state variable of a point's own friction: the ratio of its tan φ (and tan ψ) to its
#: material's (a random field of tan φ; 1 where absent)
FRICTION = "friction"


def plastic_state(state: dict[str, FloatArray], n: int) -> tuple[FloatArray, FloatArray]:
    """``state``'s plastic strain ``eps_p`` (n, 4) and equivalent plastic strain ``eps_q``
    (n,), zeros for a point set that has none yet (the zeros made only then: every
    Newton trial asks)."""
    eps_p = state["eps_p"] if "eps_p" in state else np.zeros((n, 4))
    eps_q = state["eps_q"] if "eps_q" in state else np.zeros(n)
    return eps_p, eps_q


def with_point_strength(
    update: Any, De: FloatArray, stress: FloatArray, dstrain: FloatArray,
    state: dict[str, FloatArray],
) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:  # fmt: skip
    """``update`` of a perfectly plastic (or linearly hardening) model whose strength is
    s_p (n,) times its material's at each point (``state["strength"]``).

    The yield functions are homogeneous of degree one in (σ, strength) — Tresca,
    Mohr–Coulomb and Drucker–Prager in c (φ, ψ fixed), von Mises in σ_y with κ scaled —
    and the returns are linear in the multiplier, so the point's update is exactly
    σ = s F(σ^tr / s) with the material's own F: the trial and the state are scaled by 1/s,
    the stress and the plastic increments back by s, and the tangent is F's.  Elastic
    points keep the predictor bit for bit.
    """
    sc = state.get(STRENGTH)
    if sc is None or np.all(sc == 1.0):
        return update(stress, dstrain, state)  # type: ignore[no-any-return]
    sv = np.asarray(sc, dtype=float)
    n = stress.shape[0]
    eps_p, eps_q = plastic_state(state, n)
    inner = {k: v for k, v in state.items() if k != STRENGTH}
    inner["eps_p"] = np.zeros_like(eps_p)
    inner["eps_q"] = eps_q / sv
    new, st, D = update(stress / sv[:, None], dstrain / sv[:, None], inner)
    dep = st["eps_p"]
    out = new * sv[:, None]
    elastic = ~np.any(dep != 0.0, axis=1)
    out[elastic] = (stress + dstrain @ De)[elastic]  # De symmetric
    st = {**st, "eps_p": eps_p + sv[:, None] * dep, "eps_q": st["eps_q"] * sv, STRENGTH: sv}
    return out, st, D


def _per_point(D: FloatArray, n: int) -> FloatArray:
    D = np.asarray(D, float)
    return np.broadcast_to(D, (n, 4, 4)) if D.ndim == 2 else D


def as_material_set(material: Material | Sequence[Material] | MaterialSet) -> MaterialSet:
    """A :class:`MaterialSet` from one material, a list of them, or a set."""
    if isinstance(material, MaterialSet):
        return material
    if isinstance(material, list | tuple):
        return MaterialSet(material)
    return MaterialSet([material])  # type: ignore[list-item]
