"""A plant that is not its design model: plant specifications and the state map between them.

:func:`plant_from_spec` builds the plant of a text specification (``"exact:3"``: the exact
model with three modes per link); :func:`state_map` expresses a plant state in a design
model's coordinates, so that a controller designed on one model can run on another.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> arm = Arm.from_preset()
>>> plant = plant_from_spec(arm, "exact:3")
>>> plant.model, plant.parameters.n_modes
('exact', (3, 3))
>>> state_map(arm, plant).shape
(12, 16)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.model.arm import MODELS, Arm
from flexcontrol.model.modes import quadrature
from flexcontrol.model.fem import FEM_MAX_ELEMENTS, fem_plant
from flexcontrol.model.parameters import MAX_MODES, with_modes

__all__ = ["plant_from_spec", "state_map", "with_modes", "FEM_MAX_ELEMENTS"]

def plant_from_spec(arm: Arm, spec: str) -> Arm:
    """The plant of specification ``spec``, built from ``arm``'s parameters.

    Parameters
    ----------
    arm : Arm
        The design model (its parameters are the plant's).
    spec : str
        ``KIND`` or ``KIND:N`` with KIND ``explicit`` or ``exact`` and N modes per link (1 to
        ``MAX_MODES``; default the arm's), ``fem:N`` (the finite-element arm of
        :mod:`flexcontrol.model.fem`, N elements per link), or the path of a ``.toml`` parameter
        file (the exact model of that arm, its own mode counts).

    Returns
    -------
    Arm
    """
    if not isinstance(spec, str) or not spec:
        raise InputError("plant", spec, f"must be KIND[:N] with KIND in {'/'.join(MODELS)} or a .toml file")
    if spec.endswith(".toml"):
        if not Path(spec).is_file():
            raise InputError("plant", spec, "is not a parameter file")
        return Arm.from_file(spec, model="exact")
    kind, _, n = spec.partition(":")
    if kind == "fem":     # the finite-element arm (optional extra 'fem'): N elements per link
        if not (n.isascii() and n.isdigit()) or not 1 <= int(n) <= FEM_MAX_ELEMENTS:
            raise InputError("plant", spec, f"needs N between 1 and {FEM_MAX_ELEMENTS} elements per link after 'fem:'")
        return fem_plant(arm, int(n))
    if kind not in MODELS:
        raise InputError("plant", spec, f"must be KIND[:N] with KIND in {'/'.join(MODELS)} or a .toml file")
    if not n:
        return Arm(arm.parameters, model=kind)
    if not (n.isascii() and n.isdigit()) or not 1 <= int(n) <= MAX_MODES:
        raise InputError("plant", spec, f"needs N between 1 and {MAX_MODES} modes per link after the colon")
    return Arm(with_modes(arm.parameters, int(n)), model=kind)


def state_map(design: Arm, plant: Arm) -> np.ndarray:
    """The linear map ``x_design = S x_plant`` of the design model's view of the plant state.

    The joint angles pass unchanged; each link's deflection field ``w(x) = phi_plant(x) delta``
    is expressed in the design model's modes by the projection of its kinetic-energy inner
    product (with the design model's tip loads), the inner product the design modes are
    orthonormal in. Rates map alike. With the same tip loads (a plant with more modes) the
    design modes are the plant's first modes and are orthogonal to the others, so ``S`` is the
    truncation to the first modes of each link (to round-off); with the same modes it is the
    identity (the model kind does not change the coordinates).

    Parameters
    ----------
    design, plant : Arm
        The design model and the plant (same link lengths and densities).

    Returns
    -------
    ndarray, shape (2 design.nq, 2 plant.nq)
    """
    nd, npl = design.nq, plant.nq
    T = np.zeros((nd, npl))
    T[0, 0] = T[1, 1] = 1.0
    rd, rp = 2, 2
    for i, (md, mp) in enumerate(zip(design.modes, plant.modes), start=1):
        if not (math.isclose(md.length, mp.length) and math.isclose(md.density, mp.density)):
            raise InputError(f"plant.link{i}", (mp.length, mp.density),
                             f"must have the design model's length and density {(md.length, md.density)}")
        xs, ws = quadrature(md.length)
        pd, pp = md.shape(xs), mp.shape(xs)
        cross = md.density * (pd * ws) @ pp.T
        cross += md.tip_mass * np.outer(md.phi_e, mp.phi_e) + md.tip_inertia * np.outer(md.dphi_e, mp.dphi_e)
        T[rd:rd + md.n, rp:rp + mp.n] = np.linalg.solve(md.gram(), cross)
        rd, rp = rd + md.n, rp + mp.n
    S = np.zeros((2 * nd, 2 * npl))
    S[:nd, :npl] = S[nd:, npl:] = T
    return S
