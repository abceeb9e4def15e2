"""Parametric model functions: one compiled library for every arm of a structure.

The explicit model's equations (:mod:`flexcontrol.model.equations`) are polynomials and
trigonometric terms in the state whose numbers are the model coefficients, the modal stiffness and
damping and the rotors' constant inertia. Written with those numbers as a symbolic parameter
vector ``p`` instead of constants, the generated code serves every explicit arm: an identification
candidate, a Monte Carlo draw or a user's variant of the arm then costs no C compilation (it
costs one per arm otherwise, about 0.4 s; an identification simulates a hundred candidates). The
arithmetic is the same as that of the arm's own functions (the same expressions, evaluated with
the numbers as inputs), so the results agree to round-off.

``p`` is, in order: the coefficients of
:func:`~flexcontrol.model.coefficients.model_coefficients` (sorted by name), the diagonal of K
(nq), the diagonal of D (nq) and the upper triangle of the rotors' inertia (row by row;
:func:`~flexcontrol.model.actuators.rotor_inertia_matrix`, zero without rotors). Arms with gravity
or joint friction keep their own library (their loads depend on the mode shapes in ways this
vector does not hold).
"""

from __future__ import annotations

import numpy as np

from flexcontrol.model import equations

__all__ = ["explicit_functions", "explicit_parameters", "supports"]

NQ = 6


def supports(arm) -> bool:
    """True if ``arm`` is served by the parametric explicit library."""
    return arm.explicit and arm.ideal_loads and arm.nq == NQ


def _names(arm) -> tuple[str, ...]:
    return tuple(sorted(arm.coefficients))


def explicit_parameters(arm) -> np.ndarray:
    """The parameter vector ``p`` of ``arm`` (see the module)."""
    c = arm.coefficients
    R = arm._rotors if arm._rotors is not None else np.zeros((NQ, NQ))
    iu = np.triu_indices(NQ)
    return np.concatenate([[c[k] for k in _names(arm)], np.diag(arm.stiffness_matrix),
                           np.diag(arm.damping_matrix), R[iu]]).astype(float)


def explicit_functions(names: tuple[str, ...]) -> dict:
    """CasADi functions ``fd(q, qd, u, p)``, ``ode(x, u, p)``, ``mass(q, p)``, ``bias(q, qd, p)``
    of the explicit model with coefficients ``names`` (the structure's key)."""
    import casadi as ca

    nc, nq = len(names), NQ
    p = ca.SX.sym("p", nc + 2 * nq + nq * (nq + 1) // 2)
    c = {k: p[i] for i, k in enumerate(names)}
    K, D = p[nc:nc + nq], p[nc + nq:nc + 2 * nq]
    rot = p[nc + 2 * nq:]
    q, qd, u = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("u", 2)
    ns = equations.CASADI
    Bent = dict(equations.inertia_entries(c, q, ns))
    for k, (i, j) in enumerate(zip(*np.triu_indices(nq))):
        Bent[int(i), int(j)] = Bent.get((int(i), int(j)), 0.0) + rot[k]
    h = equations.bias_entries(c, q, qd, ns)
    rhs = [(u[i] if i < 2 else 0.0) - h[i] - K[i] * q[i] - D[i] * qd[i] for i in range(nq)]
    qdd = ca.vertcat(*equations.cholesky_solve(Bent, rhs, nq, ns))
    B = ca.SX.zeros(nq, nq)
    for (i, j), v in Bent.items():
        B[i, j] = v
        B[j, i] = v
    x = ca.vertcat(q, qd)
    ode = ca.Function("ode", [x, u, p], [ca.vertcat(qd, qdd)], ["x", "u", "p"], ["xdot"])
    return {"fd": ca.Function("forward_dynamics", [q, qd, u, p], [qdd], ["q", "qd", "u", "p"], ["qdd"]),
            "ode": ode,
            "mass": ca.Function("mass_matrix", [q, p], [B], ["q", "p"], ["B"]),
            "bias": ca.Function("bias_forces", [q, qd, p], [ca.vertcat(*h)], ["q", "qd", "p"], ["h"])}
