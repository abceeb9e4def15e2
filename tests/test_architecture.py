"""The architecture as tests: imports follow the data flow, modules and functions stay small,
the package list of ``pyproject.toml`` matches the tree.

The layers, lowest first (a module may import its own layer or lower ones only; the package's
``__init__`` modules only name lazy exports and are exempt):

    base (errors, io, checks, limits, _lazy) < model < sim < linear < identify < design < planning < mpc < export
    < controllers < viz < studies (and the built-in study scripts) < report < cli
"""

from __future__ import annotations

import ast
import pathlib
import tomllib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "flexcontrol"

LAYERS = ["base", "model", "sim", "linear", "identify", "design", "planning", "mpc", "export", "controllers", "viz", "studies",
          "report", "cli"]
BASE = {"errors", "io", "checks", "limits", "_lazy"}
#: Size limits of the restructuring issue (lines); the printed coefficient table is exempt.
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def _sources():
    files = [p for p in PKG.rglob("*.py")] + [p for p in (ROOT / "studies").glob("*.py")]
    return sorted(p for p in files if "__pycache__" not in p.parts)


def _module_name(path: pathlib.Path) -> str:
    if path.parent == ROOT / "studies":
        return "flexcontrol.studies.builtin." + path.stem
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    if top in BASE or top == "":
        return 0
    if top not in LAYERS:
        raise AssertionError(f"{module}: {top!r} is in no layer; add it to LAYERS")
    return LAYERS.index(top)


def _lazy_targets() -> dict[str, str]:
    import flexcontrol

    return {k: v for k, v in flexcontrol._LAZY.items()}


def _imports(path: pathlib.Path):
    tree = ast.parse(path.read_text())
    lazy = None
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("flexcontrol"):
                    yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith("flexcontrol"):
            if node.module == "flexcontrol":
                lazy = lazy if lazy is not None else _lazy_targets()
                for a in node.names:
                    if a.name.startswith("__"):  # __version__ and friends: the package itself
                        continue
                    yield node.lineno, lazy.get(a.name, f"flexcontrol.{a.name}")
            else:
                yield node.lineno, node.module


def test_no_import_runs_against_the_data_flow():
    bad = []
    for path in _sources():
        if path.name == "__init__.py":
            continue
        me = _module_name(path)
        for line, target in _imports(path):
            if target in ("flexcontrol", "flexcontrol._lazy"):
                continue
            if _layer(target) > _layer(me):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target} ({LAYERS[_layer(target)]} above "
                           f"{LAYERS[_layer(me)]})")
    assert not bad, "\n".join(bad)


def test_modules_and_functions_are_small():
    big_modules, big_functions = [], []
    for path in _sources():
        text = path.read_text()
        n = text.count("\n")
        if n > MAX_MODULE_LINES and "coefficient" not in path.name:
            big_modules.append(f"{path.relative_to(ROOT)}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "coefficient" not in node.name:
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    big_functions.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {length} lines")
    assert not big_modules and not big_functions, "\n".join(big_modules + big_functions)


def test_package_list_matches_the_tree():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    mapped = conf.get("package-dir", {})
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in PKG.rglob("__init__.py")
               if "__pycache__" not in p.parts}
    assert on_disk | set(mapped) == listed
    for pkg, folder in mapped.items():
        assert (ROOT / folder / "__init__.py").is_file(), pkg


@pytest.mark.parametrize("helper", ["def _plt(", "def _positive(", "def _tip_deflection("])
def test_one_of_each_helper(helper):
    """Small helpers live once, in the layer that owns them, and are imported elsewhere."""
    where = [str(p.relative_to(ROOT)) for p in _sources() if helper in p.read_text()]
    assert len(where) <= 1, where


def _module_graph() -> dict[str, set[str]]:
    """``module -> modules it imports`` (every import, at module level or inside a function; an
    import of a name from a package resolves to the package's lazy target, of a name from a module
    to the module), over the package and the built-in study scripts; ``__init__`` modules are left
    out (they only name lazy exports)."""
    names = {_module_name(p): p for p in _sources() if p.name != "__init__.py"}
    graph = {}
    for me, path in names.items():
        out = set()
        for _, target in _imports(path):
            while target and target not in names:      # a name inside a module: its module
                target = target.rpartition(".")[0]
            if target and target != me:
                out.add(target)
        graph[me] = out
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_even_inside_functions():
    """A deferred import inside a function still ties two modules together: none may form a cycle."""
    cycles = _cycles(_module_graph())
    assert not cycles, "\n".join(" <-> ".join(c) for c in cycles)


def test_no_relative_imports_and_no_imports_by_string():
    """Imports are absolute, so the layer test sees them; ``import_module`` is used only by the lazy
    exports of the packages, the study registry and the CLI's plug-in loading (and for names that moved)."""
    allowed = {"flexcontrol/__init__.py", "flexcontrol/_lazy.py", "flexcontrol/studies/framework.py",
               "flexcontrol/cli/common.py", "flexcontrol/linear/system.py"}
    bad = []
    for path in _sources():
        rel = str(path.relative_to(ROOT))
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                bad.append(f"{rel}:{node.lineno} relative import")
            name = getattr(node, "attr", None) or getattr(node, "id", None)
            if name in ("import_module", "__import__") and rel not in allowed:
                bad.append(f"{rel}:{node.lineno} {name}")
    assert not bad, "\n".join(bad)
