"""Exports of the arm and its controllers for other tools: FMI 2.0 FMUs and embedded C code.

* :mod:`flexcontrol.export.fmu`: :func:`~flexcontrol.export.fmu.build_fmu`, the arm as an FMI 2.0
  FMU (model exchange and co-simulation, compiled for this host; ``flexcontrol export fmu``), with
  its ``modelDescription.xml`` from :mod:`flexcontrol.export.fmu_description`.
"""
