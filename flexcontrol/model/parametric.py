"""Parametric model functions: one compiled library for every arm of a structure.

(The exact models likewise: their numbers are the mode integrals and the other constants of
:func:`~flexcontrol.model.exact.exact_constants`, with K, D and the rotors as below; one library
per model kind and mode count.)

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
(nq), the diagonal of D (nq), the upper triangle of the rotors' inertia (row by row;
:func:`~flexcontrol.model.actuators.rotor_inertia_matrix`, zero without rotors) and each joint's
friction law (viscous, Coulomb, stiction, Stribeck and smoothing velocities; a frictionless
joint's law is exactly zero). Arms under gravity keep their own library (its potential depends on
the mode shapes in ways this vector does not hold).
"""

from __future__ import annotations

import numpy as np

from flexcontrol.model import equations

__all__ = ["explicit_functions", "explicit_parameters", "exact_parametric_functions", "exact_parameters",
           "supports", "library"]

NQ = 6


def supports(arm) -> bool:
    """True if ``arm`` is served by a parametric library: no gravity, and the explicit model with two
    modes per link or an exact model. The explicit model with other mode counts (its Lagrangian
    derivation, B truncated to first order) has no parametric library: the exact ones would give
    it other dynamics than its own functions."""
    return arm.parameters.gravity == (0.0, 0.0) and (arm.explicit or arm.exact)


def library(arm) -> tuple[tuple, str, object, np.ndarray]:
    """``(key, name, functions_factory, p)`` of the parametric library serving ``arm``."""
    if arm.explicit:
        names = tuple(sorted(arm.coefficients))
        return (("explicit-parametric", names), "fc_model_explicit_parametric",
                lambda: explicit_functions(names), explicit_parameters(arm))
    layout, values = _pack(_constants(arm))          # the mode integrals once: layout and numbers
    n = tuple(m.n for m in arm.modes)
    tag, shortening = arm.model.replace("-", "_"), arm.shortening
    return ((arm.model + "-parametric", n, layout), f"fc_model_{tag}_parametric_{n[0]}_{n[1]}",
            lambda: exact_parametric_functions(layout, n, shortening),
            np.concatenate([values, _tail(arm)]).astype(float))


def _constants(arm) -> dict:
    from flexcontrol.model.exact import exact_constants

    return exact_constants(arm.parameters, arm.modes)


def _pack(C: dict, prefix: str = "") -> tuple[tuple, list]:
    """``(layout, values)``: the entries of nested dict ``C`` in sorted key order, arrays in
    column-major order (3-d arrays as a list of matrices along their first axis)."""
    layout, values = [], []
    for k in sorted(C):
        v = C[k]
        if isinstance(v, dict):
            sub, vals = _pack(v, prefix + k + ".")
            layout += list(sub)
            values += vals
            continue
        a = np.asarray(v, dtype=float)
        layout.append((prefix + k, a.shape))
        values += list(np.concatenate([np.ravel(m, order="F") for m in a]) if a.ndim == 3 else np.ravel(a, order="F"))
    return tuple(layout), values


def _unpack(p, layout: tuple) -> tuple[dict, int]:
    """The nested dict of :func:`_pack`'s ``layout`` with CasADi entries sliced from ``p``; the count used."""
    import casadi as ca

    out: dict = {}
    k = 0
    for path, shape in layout:
        size = int(np.prod(shape)) if shape else 1
        seg = p[k:k + size]
        if len(shape) == 0:
            val = seg[0]
        elif len(shape) == 1:
            val = seg
        elif len(shape) == 2:
            val = ca.reshape(seg, shape[0], shape[1])
        else:
            m = shape[1] * shape[2]
            val = [ca.reshape(seg[i * m:(i + 1) * m], shape[1], shape[2]) for i in range(shape[0])]
        node = out
        *parents, leaf = path.split(".")
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = val
        k += size
    return out, k


#: The friction law's numbers, in the order of the parameter vector.
FRICTION = ("viscous", "coulomb", "stiction", "stribeck_velocity", "smoothing_velocity")


def _tail(arm) -> np.ndarray:
    """K's and D's diagonals, the rotors' upper triangle (row by row), the joints' friction laws."""
    nq = arm.nq
    R = arm._rotors if arm._rotors is not None else np.zeros((nq, nq))
    fr = [float(getattr(getattr(arm.parameters, j), k)) for j in ("joint1", "joint2") for k in FRICTION]
    return np.concatenate([np.diag(arm.stiffness_matrix), np.diag(arm.damping_matrix), R[np.triu_indices(nq)], fr])


def _tail_size(nq: int) -> int:
    return 2 * nq + nq * (nq + 1) // 2 + 2 * len(FRICTION)


def exact_parameters(arm) -> np.ndarray:
    """The parameter vector of an exact-model ``arm``: its constants (:func:`_pack`), then :func:`_tail`."""
    return np.concatenate([_pack(_constants(arm))[1], _tail(arm)]).astype(float)


def exact_parametric_functions(layout: tuple, n_modes: tuple[int, int], shortening: bool) -> dict:
    """``fd``, ``ode``, ``mass``, ``bias`` of the exact model (with or without the shortening)
    with every number an entry of the parameter input ``p``."""
    import casadi as ca

    from flexcontrol.model.exact import kinetic_energy_from

    nq = 2 + n_modes[0] + n_modes[1]
    n_const = sum(int(np.prod(s)) if s else 1 for _, s in layout)
    p = ca.SX.sym("p", n_const + _tail_size(nq))
    C, k = _unpack(p, layout)
    K, D, rot = p[k:k + nq], p[k + nq:k + 2 * nq], p[k + 2 * nq:]
    q, qd, u = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("u", 2)
    T = kinetic_energy_from(C, n_modes, q, qd, equations.CASADI, shortening=shortening)
    B = ca.hessian(T, qd)[0]
    h = ca.jtimes(B @ qd, q, qd) - ca.gradient(0.5 * ca.dot(qd, B @ qd), q)
    Bent = {}
    for m, (i, j) in enumerate(zip(*np.triu_indices(nq))):
        Bent[int(i), int(j)] = B[int(i), int(j)] + rot[m]
    return _functions(Bent, [h[i] for i in range(nq)], K, D, q, qd, u, p)


def _functions(Bent: dict, h: list, K, D, q, qd, u, p) -> dict:
    """The four model functions from the inertia entries, bias forces, K and D (all symbolic)."""
    import casadi as ca

    from types import SimpleNamespace

    from flexcontrol.model.loads import friction_torque

    nq = len(h)
    rhs = [(u[i] if i < 2 else 0.0) - h[i] - K[i] * q[i] - D[i] * qd[i] for i in range(nq)]
    base = 2 * nq + nq * (nq + 1) // 2            # the friction laws follow K, D and the rotors
    tail = p[p.numel() - _tail_size(nq):]
    for j in range(2):
        law = SimpleNamespace(**{k: tail[base + len(FRICTION) * j + i] for i, k in enumerate(FRICTION)})
        rhs[j] = rhs[j] - friction_torque(law, qd[j], equations.CASADI)
    qdd = ca.vertcat(*equations.cholesky_solve(Bent, rhs, nq, equations.CASADI))
    B = ca.SX.zeros(nq, nq)
    for (i, j), v in Bent.items():
        B[i, j] = v
        B[j, i] = v
    x = ca.vertcat(q, qd)
    return {"fd": ca.Function("forward_dynamics", [q, qd, u, p], [qdd], ["q", "qd", "u", "p"], ["qdd"]),
            "ode": ca.Function("ode", [x, u, p], [ca.vertcat(qd, qdd)], ["x", "u", "p"], ["xdot"]),
            "mass": ca.Function("mass_matrix", [q, p], [B], ["q", "p"], ["B"]),
            "bias": ca.Function("bias_forces", [q, qd, p], [ca.vertcat(*h)], ["q", "qd", "p"], ["h"])}


def _names(arm) -> tuple[str, ...]:
    return tuple(sorted(arm.coefficients))


def explicit_parameters(arm) -> np.ndarray:
    """The parameter vector ``p`` of ``arm`` (see the module)."""
    c = arm.coefficients
    return np.concatenate([[c[k] for k in _names(arm)], _tail(arm)]).astype(float)


def explicit_functions(names: tuple[str, ...]) -> dict:
    """CasADi functions ``fd(q, qd, u, p)``, ``ode(x, u, p)``, ``mass(q, p)``, ``bias(q, qd, p)``
    of the explicit model with coefficients ``names`` (the structure's key)."""
    import casadi as ca

    nc, nq = len(names), NQ
    p = ca.SX.sym("p", nc + _tail_size(nq))
    c = {k: p[i] for i, k in enumerate(names)}
    K, D = p[nc:nc + nq], p[nc + nq:nc + 2 * nq]
    rot = p[nc + 2 * nq:]
    q, qd, u = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("u", 2)
    ns = equations.CASADI
    Bent = dict(equations.inertia_entries(c, q, ns))
    for k, (i, j) in enumerate(zip(*np.triu_indices(nq))):
        Bent[int(i), int(j)] = Bent.get((int(i), int(j)), 0.0) + rot[k]
    return _functions(Bent, equations.bias_entries(c, q, qd, ns), K, D, q, qd, u, p)
