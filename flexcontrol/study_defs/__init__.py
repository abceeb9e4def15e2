"""The registered studies, one module each (see :mod:`flexcontrol.studies`).

A study module defines ``NAME``, ``TITLE`` and ``run(arm, out_dir, *, quick, progress)``
returning a :class:`flexcontrol.studies.StudyResult`; it is discovered by
:data:`flexcontrol.studies.STUDIES` without further registration.
"""
