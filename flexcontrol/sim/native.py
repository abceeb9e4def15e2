"""Compiled model functions: re-exports of the one compile-and-load path.

The implementation lives in :mod:`flexcontrol.model.native` (the model layer compiles its own
functions, and a lower layer cannot import this one); this module keeps the simulator's
public names.
"""

from flexcontrol.model.native import (COMPILE_TIMEOUT_S, MAX_CACHED, build_library, cache_dir,  # noqa: F401
                                      compile_function, compiler_available, load_library)

__all__ = ["compile_function", "cache_dir", "compiler_available", "build_library", "load_library",
           "COMPILE_TIMEOUT_S", "MAX_CACHED"]
