"""Order of the gallery's examples: along the data flow, model first, designs last."""

from __future__ import annotations

from pathlib import Path

#: Example files in reading order; files not listed follow, alphabetically.
ORDER = (
    "plot_modal_table.py",
    "plot_open_loop_pulse.py",
    "plot_model_fidelity.py",
    "plot_steady_rotation.py",
    "plot_lqr_setpoint.py",
    "plot_place_vs_pd.py",
    "plot_lqg_sensors.py",
    "plot_margins_bode.py",
    "plot_spillover.py",
    "plot_tip_plan.py",
    "plot_linear_mpc.py",
    "plot_fmu_export.py",
    "plot_custom_study.py",
    "plot_dask_monte_carlo.py",
)


class ExampleOrder:
    """Sort key of sphinx-gallery's ``within_subsection_order`` (instantiated with the folder).

    Parameters
    ----------
    src_dir : str or path
        The gallery folder (unused; sphinx-gallery passes it).
    """

    def __init__(self, src_dir):
        self.src_dir = src_dir

    def __call__(self, filename) -> tuple[int, str]:
        name = Path(filename).name
        return (ORDER.index(name) if name in ORDER else len(ORDER), name)

    def __repr__(self) -> str:
        return f"<{type(self).__name__}>"
