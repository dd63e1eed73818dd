"""Closed-form failure states of the soil models in the laboratory element tests.

Perfect plasticity (or the residual/peak strength of a softening Mohr–Coulomb soil) along
the paths of :mod:`cmpm.lab`, from an isotropic stress −p0 (p0 > 0 is compression), the
lateral stress held at −p0 and the axial (y) stress driven to failure:

* ``triaxial_compression`` (σ_r = −p0, axial the major compression),
* ``triaxial_extension``   (σ_r = −p0, axial the minor compression),
* ``biaxial``              (plane strain ε_zz = 0, σ_xx = −p0, axial compression).

Compression-positive magnitudes σ_1 >= σ_2 >= σ_3, N_φ = (1 + sin φ)/(1 − sin φ):

* Mohr–Coulomb: σ_1 = N_φ σ_3 + 2 c √N_φ.  In plane strain the face return keeps
  dε_zz^p = 0, so σ_zz stays the intermediate stress and the criterion is the same.
  Tresca is φ = 0 (σ_1 − σ_3 = 2 su), von Mises q = √(3 J2) = σ_y (plane strain:
  σ_1 − σ_3 = 2 σ_y / √3, from s_zz = 0 in steady isochoric flow).
* Drucker–Prager f = √J2 + η p − ξ c (p = tr σ / 3, tension positive) with the plastic
  potential's η_ψ: triaxial compression q = (η p0 + ξ c) / (1/√3 − η/3), extension
  q = (η p0 + ξ c) / (1/√3 + η/3); plane strain from steady flow with dε_zz^p = 0:
  s_zz = −⅔ η_ψ √J2, so with d = (σ_1 − σ_3)/2 and w = √(1 − η_ψ²/3),
  d = (η p0 + ξ c) / (1/w − η − η η_ψ / (3 w)).

The dilatancy ratio of steady flow in triaxial compression, dε_v / dε_a (strains tension
positive, so dilation makes it negative):

* Mohr–Coulomb on its σ_2 = σ_3 edge: −2 sin ψ / (1 − sin ψ);
* Drucker–Prager: η_ψ / (η_ψ/3 − 1/√3); von Mises and Tresca: 0.

Softening Mohr–Coulomb: ``strength = "residual"`` (default, the end of a long path) or
``"peak"``.  Models outside these (hardening von Mises, a tension cut-off that the
failure state would reach) are refused: there is no closed form here.
"""

from __future__ import annotations

import numpy as np

from ..errors import CmpmInputError

PATHS = ("triaxial_compression", "triaxial_extension", "biaxial")


def _mc(c: float, phi: float, p0: float, path: str) -> float:
    """Axial stress (tension positive) of Mohr–Coulomb failure, φ in radians."""
    n = (1.0 + np.sin(phi)) / (1.0 - np.sin(phi))
    if path == "triaxial_extension":  # radial is σ_1 = p0
        return -(p0 - 2.0 * c * np.sqrt(n)) / n
    return -(n * p0 + 2.0 * c * np.sqrt(n))


def _parameters(material: object, strength: str) -> tuple[str, dict[str, float]]:
    """(kind, parameters) of the closed forms: ``mc`` (c, φ, ψ in radians) or ``dp``."""
    from ..materials.mohr_coulomb import DruckerPrager, MohrCoulomb, Tresca, dp_constants
    from ..materials.von_mises import VonMises

    if strength not in ("peak", "residual"):
        raise CmpmInputError("strength", strength, "must be peak or residual")
    if isinstance(material, VonMises):
        if float(material.H) != 0.0:
            raise CmpmInputError("H", material.H, "the closed forms are for perfect plasticity")
        return "dp", {"eta": 0.0, "xi": 1.0, "eta_psi": 0.0, "c": material.sigma_y / np.sqrt(3)}
    if isinstance(material, Tresca):
        return "mc", {"c": float(material.su), "phi": 0.0, "psi": 0.0, "tension": np.inf}
    if isinstance(material, MohrCoulomb):
        c, phi, psi = float(material.c), float(material.phi), float(material.psi)
        if material.softening is not None and strength == "residual":
            s = material.softening
            c, phi, psi = float(s.c), float(s.phi), float(s.psi)
        t = np.inf if material.tension_cutoff is None else float(material.tension_cutoff)
        return "mc", {"c": c, "phi": np.radians(phi), "psi": np.radians(psi), "tension": t}
    if isinstance(material, DruckerPrager):
        eta, xi = dp_constants(np.radians(float(material.phi)), material.match)
        eta_psi, _ = dp_constants(np.radians(float(material.psi)), material.match)
        return "dp", {"eta": eta, "xi": xi, "eta_psi": eta_psi, "c": float(material.c)}
    raise CmpmInputError(
        "material", getattr(material, "name", type(material).__name__),
        "has no closed-form failure state (von_mises with H = 0, tresca, mohr_coulomb, "
        "drucker_prager)",
    )  # fmt: skip


def failure_stress(material: object, path: str, p0: float, strength: str = "residual") -> float:
    """σ_yy [kPa] (tension positive) at failure along ``path`` from −p0 (see the module)."""
    if path not in PATHS:
        raise CmpmInputError("path", path, f"must be one of {', '.join(PATHS)}")
    kind, prm = _parameters(material, strength)
    if kind == "mc":
        axial = _mc(prm["c"], prm["phi"], p0, path)
        if max(axial, -p0) > prm["tension"]:
            raise CmpmInputError(
                "tension_cutoff", prm["tension"], f"the {path} failure state would reach it"
            )
        return float(axial)
    eta, xi, eta_psi, c = prm["eta"], prm["xi"], prm["eta_psi"], prm["c"]
    k = eta * p0 + xi * c
    if path == "triaxial_compression":
        return float(-p0 - k / (1.0 / np.sqrt(3.0) - eta / 3.0))
    if path == "triaxial_extension":
        return float(-p0 + k / (1.0 / np.sqrt(3.0) + eta / 3.0))
    w = np.sqrt(1.0 - eta_psi**2 / 3.0)
    return float(-p0 - 2.0 * k / (1.0 / w - eta - eta * eta_psi / (3.0 * w)))


def dilatancy_ratio(material: object, strength: str = "residual") -> float:
    """dε_v / dε_a of steady plastic flow in triaxial compression (strains tension
    positive: dilation gives a negative ratio)."""
    kind, prm = _parameters(material, strength)
    if kind == "mc":
        s = np.sin(prm["psi"])
        return float(-2.0 * s / (1.0 - s))
    e = prm["eta_psi"]
    return float(e / (e / 3.0 - 1.0 / np.sqrt(3.0)))
