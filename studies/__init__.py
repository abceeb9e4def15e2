"""The built-in design studies, one readable script each.

Each file is a complete study written against flexcontrol's public API: copy one to start your
own and run it with ``flexcontrol study run PATH.py`` (same framework: resumable sweeps,
executors, atomic results, report). Installed as :mod:`flexcontrol.studies.builtin`.
"""
