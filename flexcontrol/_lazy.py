"""Lazy re-exports for package ``__init__`` modules (heavy imports happen on first use)."""

from __future__ import annotations

from importlib import import_module


def lazy_exports(package: str, mapping: dict[str, str]):
    """Return ``(__getattr__, __dir__, __all__)`` that import ``mapping[name]`` on first access.

    ``mapping`` maps an exported name to the module (relative to ``package`` when it starts
    with a dot) that defines it.
    """
    targets = {k: (package + v if v.startswith(".") else v) for k, v in mapping.items()}

    def __getattr__(name: str):
        if name in targets:
            return getattr(import_module(targets[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(targets)

    return __getattr__, __dir__, sorted(targets)
