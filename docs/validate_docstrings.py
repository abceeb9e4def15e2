"""numpydoc's validation of every public docstring: counts per check, and the checks that must stay clean.

Public names: ``flexcontrol.__all__`` and each subpackage's ``__all__`` (the API reference's
names), with the public methods of the classes among them. Each docstring goes through
``numpydoc.validate.validate``; the script prints how many docstrings fail each check and, with
``--strict``, exits 1 if any docstring fails one of :data:`ENFORCED` (checks the package meets
today, so that a regression is caught).

Usage::

    python docs/validate_docstrings.py            # counts per check
    python docs/validate_docstrings.py --strict   # also fail on an enforced check
"""

from __future__ import annotations

import argparse
import collections
import importlib
import inspect
import pkgutil
import sys

#: Checks every public docstring passes today, enforced from now on: a docstring exists (GL08),
#: only known section names in numpydoc's order (GL06, GL07), parameter types spelled as numpydoc
#: wants (PR06), a return type without a name where only one is returned (RT02), generators
#: document what they yield (YD01).
ENFORCED = ("GL08", "GL06", "GL07", "PR06", "RT02", "YD01")


def public_objects():
    """``(dotted name, object)`` of every public name and of the public methods of public classes."""
    import flexcontrol

    seen = {}
    mods = [flexcontrol] + [importlib.import_module(f"flexcontrol.{m.name}") for m in pkgutil.iter_modules(flexcontrol.__path__)
                            if m.ispkg]
    for mod in mods:
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if inspect.ismodule(obj) or not (callable(obj) or inspect.isclass(obj)):
                continue
            key = f"{obj.__module__}.{getattr(obj, '__qualname__', name)}"
            seen.setdefault(key, obj)
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(member):
                        seen.setdefault(f"{key}.{attr}", member)
    return sorted(seen.items())


def validate_all():
    from numpydoc.validate import validate

    counts, failing = collections.Counter(), collections.defaultdict(list)
    objs = public_objects()
    for name, _ in objs:
        try:
            res = validate(name)
        except Exception as err:       # an object numpydoc cannot import by that name
            counts["import"] += 1
            failing["import"].append(f"{name}: {type(err).__name__}")
            continue
        for code, _msg in res["errors"]:
            counts[code] += 1
            failing[code].append(name)
    return len(objs), counts, failing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strict", action="store_true", help="exit 1 if an enforced check fails")
    args = ap.parse_args(argv)
    n, counts, failing = validate_all()
    print(f"numpydoc validation of {n} public docstrings (functions, classes, public methods)")
    for code, c in sorted(counts.items(), key=lambda kv: -kv[1]):
        print(f"  {code:7s} {c:5d}{'  (enforced)' if code in ENFORCED else ''}")
    bad = {code: failing[code] for code in ENFORCED if failing.get(code)}
    for code, names in bad.items():
        print(f"enforced check {code} fails for: {', '.join(names[:8])}" + (" ..." if len(names) > 8 else ""))
    return 1 if args.strict and bad else 0


if __name__ == "__main__":
    sys.exit(main())
