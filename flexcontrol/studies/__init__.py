"""Design studies: the framework (registry, atomic results, resumable sweeps, executors) and the built-in studies."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "STUDIES": ".framework",
    "StudyResult": ".framework",
    "run_study": ".framework",
    "run_cases": ".framework",
})
