"""python-control's optional slycot is not a dependency: every control function the designs call
(``lqr``, ``dlqr``, ``lqe``, ``dlqe``, ``place``, and ``disk_margins`` on single loops) works
without it. Checked in a fresh interpreter in which ``import slycot`` fails."""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import sys
    sys.modules["slycot"] = None          # import slycot raises ImportError from here on
    import math
    from flexcontrol import Arm, design_lqg, design_lqr, design_place, loop_margins
    arm = Arm.from_preset()
    dlqr = design_lqr(arm, theta_ref=(0.5, 0.5), discrete=True)
    for d in (design_lqr(arm, theta_ref=(0.5, 0.5)), dlqr, design_place(arm, theta_ref=(0.5, 0.5)),
              design_lqg(arm, theta_ref=(0.5, 0.5))):
        assert d.stable, d.name
    m = loop_margins(arm, dlqr)
    assert m.success and all(math.isfinite(c.disk_margin) for c in m.channels.values()), m.message
    assert "slycot" not in sys.modules or sys.modules["slycot"] is None
    print("ok")
""")


def test_designs_and_margins_need_no_slycot():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stdout + out.stderr
