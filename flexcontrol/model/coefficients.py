"""Constant coefficients of the explicit model (b-, t- and h-coefficients).

:func:`published_coefficients` evaluates the coefficient list exactly as printed in De Luca &
Siciliano's explicit model. :data:`CORRECTIONS` holds the coefficients found wrong against the
independent Lagrangian derivation (:mod:`flexcontrol.model.derivation`); :func:`model_coefficients`
applies them and is what the model uses. ``docs/errata.md`` gives the evidence for each.

Notation (SI): ``A = m2 d2 + mp l2`` (kg m); ``Jb = Jh2 + Jo2 + Jp + mp l2^2`` (kg m^2);
``M1 = mh2 + m2 + mp`` (kg); ``V2j = v2j + mp phi2j,e`` (kg); ``W2j = w2j + Jp phi2j,e' + mp l2
phi2j,e`` (kg m); ``pij = phi_ij,e`` (dimensionless), ``dij = phi_ij,e'`` (1/m).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Callable, Mapping

from flexcontrol.model.modes import LinkModes
from flexcontrol.model.parameters import ArmParameters

__all__ = ["published_coefficients", "model_coefficients", "CORRECTIONS", "Correction"]


def _base(p: ArmParameters, modes: tuple[LinkModes, LinkModes]) -> dict[str, float]:
    m1, m2 = modes
    l1, l2 = p.link1.length, p.link2.length
    mp, Jp = p.payload.mass, p.payload.inertia
    s = dict(
        l1=l1, l2=l2, mp=mp, Jp=Jp,
        m1=p.link1.mass, m2=p.link2.mass, d2=p.link2.com,
        Jo1=p.link1.joint_inertia, Jo2=p.link2.joint_inertia,
        Jh1=p.hub1.inertia, Jh2=p.hub2.inertia, mh2=p.hub2.mass,
        p11=m1.phi_e[0], p12=m1.phi_e[1], d11=m1.dphi_e[0], d12=m1.dphi_e[1],
        p21=m2.phi_e[0], p22=m2.phi_e[1], d21=m2.dphi_e[0], d22=m2.dphi_e[1],
        v21=m2.v[0], v22=m2.v[1], w11=m1.w[0], w12=m1.w[1], w21=m2.w[0], w22=m2.w[1],
    )
    s["A"] = s["m2"] * s["d2"] + mp * l2
    s["Jb"] = s["Jh2"] + s["Jo2"] + Jp + mp * l2**2
    s["M1"] = s["mh2"] + s["m2"] + mp
    s["V21"] = s["v21"] + mp * s["p21"]
    s["V22"] = s["v22"] + mp * s["p22"]
    s["W21"] = s["w21"] + Jp * s["d21"] + mp * l2 * s["p21"]
    s["W22"] = s["w22"] + Jp * s["d22"] + mp * l2 * s["p22"]
    return s


def published_coefficients(p: ArmParameters, modes: tuple[LinkModes, LinkModes]) -> dict[str, float]:
    """All coefficients exactly as printed (two modes per link).

    Returns
    -------
    dict
        Keys ``b111 ... b661``, ``t11 ... t32``, ``h101 ... h606`` (SI units of their terms).
    """
    if modes[0].n != 2 or modes[1].n != 2:
        raise ValueError("the explicit model has two modes per link")
    s = _base(p, modes)
    l1, l2, A, Jb, M1 = s["l1"], s["l2"], s["A"], s["Jb"], s["M1"]
    p11, p12, d11, d12 = s["p11"], s["p12"], s["d11"], s["d12"]
    p21, p22, d21, d22 = s["p21"], s["p22"], s["d21"], s["d22"]
    V21, V22, W21, W22 = s["V21"], s["V22"], s["W21"], s["W22"]
    mp, Jp = s["mp"], s["Jp"]
    c: dict[str, float] = {}
    # ---- inertia matrix
    c["b111"] = (s["Jh1"] + s["Jo1"] + s["Jh2"] + s["mh2"] * l1**2 + s["Jo2"] + s["m2"] * l1**2
                 + Jp + mp * (l1**2 + l2**2))
    c["b112"] = 2 * A * l1
    c["b113"] = 2 * A
    c["b114"] = -2 * l1
    c["b121"] = Jb
    c["b122"] = A * l1
    c["b123"] = A
    c["b124"] = -l1
    c["b131"] = s["w11"] + Jb * d11 + M1 * l1 * p11
    c["b132"] = A * (p11 + l1 * d11)
    c["b133"] = -(p11 + l1 * d11)
    c["b134"] = -A * (p11 * d12 - p12 * d11)
    c["b141"] = s["w12"] + Jb * d12 + M1 * l1 * p12
    c["b142"] = A * (p12 + l1 * d12)
    c["b143"] = -(p12 + l1 * d12)
    c["b144"] = -A * (p12 * d11 - p11 * d12)
    c["b151"] = s["w21"] + Jp * d21 + mp * l2 * p21
    c["b152"] = V21 * l1
    c["b153"] = V21
    c["b161"] = s["w22"] + Jp * d22 + mp * l2 * p22
    c["b162"] = V22 * l1
    c["b163"] = V22
    c["b221"] = Jb
    c["b231"] = Jb * d11
    c["b232"] = A * p11
    c["b233"] = -p11
    c["b234"] = -A * p11
    c["b241"] = Jb * d12
    c["b242"] = A * p12
    c["b243"] = -p12
    c["b244"] = -A * p12
    c["b251"] = W21
    c["b261"] = W22
    c["b331"] = s["m1"]
    c["b332"] = 2 * A * p11 * d11
    c["b333"] = -2 * p11 * d11
    c["b341"] = 0.0
    c["b342"] = A * (p11 * d12 + p12 * d11)
    c["b343"] = -(p11 * d12 + p12 * d11)
    c["b351"] = W21 * d11
    c["b352"] = V21 * p11
    c["b353"] = -V21 * p11
    c["b361"] = W22 * d11
    c["b362"] = V22 * p11
    c["b363"] = -V22 * p11
    c["b441"] = s["m1"]
    c["b442"] = 2 * A * p12 * d12
    c["b443"] = -2 * p12 * d12
    c["b451"] = W21 * d12
    c["b452"] = V21 * p12
    c["b453"] = -V21 * p12
    c["b461"] = W22 * d12
    c["b462"] = V22 * p12
    c["b463"] = -V22 * p12
    c["b551"] = s["m2"]
    c["b561"] = 0.0
    c["b661"] = s["m2"]
    # ---- t-coefficients
    c["t11"] = p11 - l1 * d11
    c["t12"] = p12 - l1 * d12
    c["t21"] = V21
    c["t22"] = V22
    c["t31"] = d11
    c["t32"] = d12
    # ---- h1
    c["h101"] = -2 * A * l1
    c["h102"] = 2 * A * (p11 - l1 * d11)
    c["h103"] = 2 * A * (p12 - l1 * d12)
    c["h104"] = -2 * V21 * l1
    c["h105"] = -2 * V22 * l1
    c["h106"] = -A * l1
    c["h107"] = -A * l1 * d11
    c["h108"] = -2 * A * l1 * d12
    c["h109"] = -2 * V21 * l1
    c["h110"] = -2 * V22 * l1
    c["h111"] = -2 * V21 * l1 * d11
    c["h112"] = -2 * V22 * l1 * d11
    c["h113"] = -2 * V21 * l1 * d12
    c["h114"] = -2 * V22 * l1 * d12
    c["h115"] = 2 * A
    c["h116"] = A
    c["h117"] = -V21
    c["h118"] = -V22
    c["h119"] = -2 * l1
    c["h120"] = -l1
    c["h121"] = -(p11 + l1 * d11)
    c["h122"] = -(p12 + l1 * d12)
    c["h123"] = -A * (p11 * d12 - p12 * d11)
    c["h124"] = -A * (p12 * d11 - p11 * d12)
    # ---- h2
    c["h201"] = A * l1
    c["h202"] = 2 * A * p11
    c["h203"] = 2 * A * p12
    c["h204"] = -A
    c["h205"] = -V21
    c["h206"] = -V22
    c["h207"] = l1
    c["h208"] = p11 + l1 * d11
    c["h209"] = p12 + l1 * d12
    c["h210"] = A * (p11 * d12 - p12 * d11)
    c["h211"] = A * (p12 * d11 - p11 * d12)
    c["h212"] = p11 * d11
    c["h213"] = p11 * d12 + p12 * d11
    c["h214"] = V21 * p11
    c["h215"] = V22 * p11
    c["h216"] = p12 * d12
    c["h217"] = V21 * p12
    c["h218"] = V22 * p12
    # ---- h3
    c["h301"] = -A * (p11 - l1 * d11)
    c["h302"] = -2 * A * p11
    c["h303"] = 2 * A * (p12 * d11 - p11 * d12)
    c["h304"] = -2 * V21 * p11
    c["h305"] = -2 * V22 * p11
    c["h306"] = -A * p11
    c["h307"] = -2 * A * p11 * d11
    c["h308"] = -2 * A * p11 * d12
    c["h309"] = -2 * V21 * p11
    c["h310"] = -2 * V22 * p11
    c["h311"] = -2 * V21 * p11 * d11
    c["h312"] = -2 * V22 * p11 * d11
    c["h313"] = -2 * V21 * p11 * d12
    c["h314"] = -2 * V22 * p11 * d12
    c["h315"] = -(p11 + l1 * d11)
    c["h316"] = -p11
    c["h317"] = -2 * p11 * d11
    c["h318"] = -(p11 * d12 + p12 * d11)
    c["h319"] = -A * p11
    c["h320"] = -V21 * p11
    c["h321"] = -V22 * p11
    c["h322"] = -A * (p11 * d12 - p12 * d11)
    # ---- h4
    c["h401"] = -A * (p12 - l1 * d12)
    c["h402"] = -2 * A * p12
    c["h403"] = 2 * A * (p11 * d12 - p12 * d11)
    c["h404"] = -2 * V21 * p12
    c["h405"] = -2 * V22 * p12
    c["h406"] = -A * p12
    c["h407"] = -2 * A * p12 * d11
    c["h408"] = -2 * A * p12 * d12
    c["h409"] = -2 * V21 * p12
    c["h410"] = -2 * V22 * p12
    c["h411"] = -2 * V21 * p12 * d11
    c["h412"] = -2 * V22 * p12 * d12
    c["h413"] = -2 * V21 * p12 * d11
    c["h414"] = -2 * V22 * p12 * d12
    c["h415"] = -(p12 + l1 * d12)
    c["h416"] = -p12
    c["h417"] = -(p11 * d12 + p12 * d11)
    c["h418"] = -2 * p12 * d12
    c["h419"] = -A * p12
    c["h420"] = -V21 * p12
    c["h421"] = -V22 * p12
    c["h422"] = -A * (p12 * d11 - p11 * d12)
    # ---- h5, h6
    for j, V in ((5, V21), (6, V22)):
        c[f"h{j}01"] = V * l1
        c[f"h{j}02"] = 2 * V * p11
        c[f"h{j}03"] = 2 * V * p12
        c[f"h{j}04"] = V
        c[f"h{j}05"] = -V * p11
        c[f"h{j}06"] = -V * p12
    return c


class Correction:
    """One corrected coefficient: printed form, corrected form (text) and its evaluation."""

    def __init__(self, name: str, published: str, corrected: str, fn: Callable[[dict], float]):
        self.name, self.published, self.corrected, self.fn = name, published, corrected, fn

    def __repr__(self) -> str:
        return f"Correction({self.name}: {self.published} -> {self.corrected})"


#: Coefficients corrected against the independent derivation (see docs/errata.md).
CORRECTIONS: Mapping[str, Correction] = MappingProxyType({
    "h107": Correction("h107", "-(m2 d2 + mp l2) l1 phi'11,e", "-2 (m2 d2 + mp l2) l1 phi'11,e",
                       lambda s: -2 * s["A"] * s["l1"] * s["d11"]),
    "h117": Correction("h117", "-(v21 + mp phi21,e)", "v21 + mp phi21,e", lambda s: s["V21"]),
    "h118": Correction("h118", "-(v22 + mp phi22,e)", "v22 + mp phi22,e", lambda s: s["V22"]),
    "h412": Correction("h412", "-2 (v22 + mp phi22,e) phi12,e phi'12,e",
                       "-2 (v22 + mp phi22,e) phi12,e phi'11,e",
                       lambda s: -2 * s["V22"] * s["p12"] * s["d11"]),
    "h413": Correction("h413", "-2 (v21 + mp phi21,e) phi12,e phi'11,e",
                       "-2 (v21 + mp phi21,e) phi12,e phi'12,e",
                       lambda s: -2 * s["V21"] * s["p12"] * s["d12"]),
})


def model_coefficients(p: ArmParameters, modes: tuple[LinkModes, LinkModes]) -> dict[str, float]:
    """The coefficients the model uses: the published list with :data:`CORRECTIONS` applied."""
    c = published_coefficients(p, modes)
    s = _base(p, modes)
    for name, corr in CORRECTIONS.items():
        c[name] = float(corr.fn(s))
    return c
