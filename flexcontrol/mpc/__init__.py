"""Model predictive control: the problem statement, linear MPC on OSQP, nonlinear MPC on CasADi (IPOPT, RTI)."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "MPCProblem": ".problem",
    "MPCWeights": ".weights",
    "MPCConstraints": ".problem",
    "OSQPSettings": ".problem",
    "MPCStatistics": ".metrics",
    "closed_loop_cost": ".metrics",
    "constraint_violation": ".metrics",
    "LinearMPC": ".linear",
    "NonlinearMPC": ".nonlinear",
    "build": ".factory",
    "KINDS": ".factory",
    "CompiledRTI": ".compiled_rti",
    "compiled_rti": ".compiled_rti",
})
