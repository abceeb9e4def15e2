"""PDF reports of stored study results, typeset with Typst."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "build_report": ".build",
    "find_results": ".build",
})
