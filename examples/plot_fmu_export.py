"""
The arm as an FMU, simulated in an FMI host
===========================================

:func:`flexcontrol.export.fmu.build_fmu` (on the command line ``flexcontrol export fmu --out
arm.fmu``) writes the benchmark arm as an FMI 2.0 Functional Mock-up Unit, model exchange and
co-simulation in one file, compiled for this machine. Here it is written into a temporary folder
and simulated with `fmpy <https://github.com/CATIA-Systems/FMPy>`_, a Python FMI host, in both of
its interfaces, on the bang-bang shoulder pulse of the other examples (+0.2 N m for 0.5 s, then
−0.2 N m for 0.5 s, then zero); flexcontrol's own :func:`~flexcontrol.sim.simulate` of the same
torque is the reference.

* **Co-simulation**: the FMU integrates each 1 ms communication step itself, with the
  simulator's own integrator (adaptive DOP853, relative tolerance 1e-8): the same numbers as
  ``simulate(..., dt=1e-3)``, to round-off.
* **Model exchange**: the FMU gives the host the state derivatives and the host's solver (fmpy's
  CVODE) integrates them; on this undamped arm its tolerance must be tight (1e-10 here) for the
  joint angles to agree to about 1e-8 rad.

The FMU's inputs are the joint torques ``tau1``, ``tau2`` (N m); its outputs the joint angles
``theta1``, ``theta2`` (rad), the tip position ``tip_x``, ``tip_y`` (m), the links' tip
deflections ``w1``, ``w2`` (m) and root curvatures ``kappa1``, ``kappa2`` (1/m). See
:doc:`../fmu` for the variables, the failure messages and the use in Simulink, OpenModelica and
Dymola. Without fmpy installed (``pip install fmpy``) the FMU is still built and described, and
only flexcontrol's run is plotted.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.export.fmu import build_fmu

try:
    import fmpy
except ImportError:  # the FMI host is optional
    fmpy = None
    print("fmpy is not installed (pip install fmpy): the FMU is built but not simulated")

arm = fc.Arm.from_preset()  # the benchmark arm: explicit model, 2 modes per link
duration = 2.0              # s
reference = fc.simulate(arm, np.zeros(arm.nq), duration=duration, torque="pulse:0.2,0,0.5", dt=1e-3)
print(f"flexcontrol: {reference.status}, θ1(2 s) = {reference.q[-1, 0]:.6f} rad")

# %%
# Build the FMU
# -------------
# The build generates C code from the model's expressions, compiles it with the system C compiler
# (``$CC``) and zips it with its ``modelDescription.xml``; a repeated build comes from the compile
# cache. The FMU holds its C source too (``sources/flexarm.c``), to be compiled on another platform.

workdir = tempfile.TemporaryDirectory(prefix="flexcontrol-fmu-")  # removed at the end
fmu = build_fmu(arm, Path(workdir.name) / "arm.fmu")
print(f"{fmu.path.name}: {fmu.size_bytes / 1e3:.0f} kB, {fmu.platform}, built in {fmu.build_seconds:.2f} s")
print("inputs:", ", ".join(fmu.inputs))
print("outputs:", ", ".join(fmu.outputs))

# %%
# Simulate it in the host
# -----------------------
# The torque goes in as a table of (time, tau1, tau2) rows; a repeated time marks a jump.

results = {}
if fmpy is not None:
    rows = [(0.0, 0.2, 0.0), (0.5, 0.2, 0.0), (0.5, -0.2, 0.0), (1.0, -0.2, 0.0), (1.0, 0.0, 0.0), (duration, 0.0, 0.0)]
    torque = np.array(rows, dtype=[("time", float), ("tau1", float), ("tau2", float)])
    outputs = ["theta1", "theta2", "tip_x", "tip_y"]
    results["co-simulation"] = fmpy.simulate_fmu(
        str(fmu.path), stop_time=duration, input=torque, output=outputs, output_interval=1e-3)
    me = fmpy.simulate_fmu(str(fmu.path), stop_time=duration, input=torque, output=outputs, output_interval=1e-3,
                           fmi_type="ModelExchange", relative_tolerance=1e-10)
    _, first = np.unique(me["time"], return_index=True)  # the torque jumps are recorded twice
    results["model exchange (CVODE)"] = me[first]
    for name, res in results.items():
        err = max(np.max(np.abs(res[v] - reference.q[:, k])) for k, v in enumerate(("theta1", "theta2")))
        print(f"{name:22s}: θ1(2 s) = {res['theta1'][-1]:.6f} rad, largest joint-angle difference "
              f"from flexcontrol {err:.1e} rad")

# %%
# The joint angles of the FMU lie on flexcontrol's. The lower panel shows how far apart they are;
# co-simulation differences that are exactly zero (the same integrator on the same compiled model)
# have no point on the logarithmic scale and are named in the title instead.

fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
for k in range(2):
    axes[0].plot(reference.t, reference.q[:, k], color=f"C{k}", lw=4, alpha=0.3, label=f"θ{k + 1}, flexcontrol")
exact = []
for (name, res), style in zip(results.items(), ("--", ":")):
    for k, v in enumerate(("theta1", "theta2")):
        axes[0].plot(res["time"], res[v], style, color=f"C{k}", label=f"θ{k + 1}, FMU {name}")
        diff = np.abs(res[v] - reference.q[:, k])
        if np.any(diff > 0):
            axes[1].semilogy(res["time"], np.where(diff > 0, diff, np.nan), style, color=f"C{k}",
                             label=f"θ{k + 1}, {name}")
        else:
            exact.append(f"θ{k + 1}")
axes[0].set_ylabel("joint angle (rad)")
fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncol=3, fontsize="small")
axes[1].set(xlabel="time (s)", ylabel="|FMU − flexcontrol| (rad)")
if exact:
    axes[1].set_title(f"co-simulation: {', '.join(exact)} identical to flexcontrol", fontsize="medium")
if axes[1].lines:
    axes[1].legend(fontsize="small", loc="lower right")

workdir.cleanup()
