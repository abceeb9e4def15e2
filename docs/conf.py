"""Sphinx configuration of the flexcontrol documentation.

The API reference is generated here, at every build, from the packages' ``__all__`` lists: one
page per public package or module (``docs/api/<name>.rst``) with an autosummary table whose
entries get their own pages (``docs/api/generated/``). A name added to an ``__all__`` appears in
the reference at the next build; a name removed disappears (stale pages are deleted). Each object
is documented once, at its home (the package or module whose ``__all__`` lists it and whose name
prefixes the object's ``__module__``); the top-level ``flexcontrol`` page links to those homes and
documents only the names that have none (aliases such as ``build_controller``).

The gallery (``examples/plot_*.py``) is run by sphinx-gallery with matplotlib's Agg backend.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from sphinx.pycode import ModuleAnalyzer  # noqa: E402
from sphinx.errors import PycodeError  # noqa: E402

import flexcontrol  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
API = HERE / "api"
GENERATED = API / "generated"

# -- project ---------------------------------------------------------------------------------------
project = "flexcontrol"
author = "the flexcontrol authors"
copyright = "flexcontrol authors, BSD-3-Clause"
release = flexcontrol.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build", "**.ipynb_checkpoints", "auto_examples/*.py", "auto_examples/*.ipynb",
                    "auto_examples/*.zip", "auto_examples/*.json"]

# -- autodoc / autosummary / numpydoc ------------------------------------------------------------
autosummary_generate = True
autosummary_generate_overwrite = True
autosummary_ignore_module_all = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autodoc_class_signature = "mixed"
numpydoc_show_class_members = False      # the class template lists members with autodoc
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()
add_module_names = False

# Docstrings write absolute values as |z|, |u1|, ... which reST reads as substitution references;
# these definitions make them render as written.
_ABSOLUTE_VALUES = ("z", "u1", "u2", "u_i", "du_i/dt")
rst_prolog = "".join(f".. |{v}| replace:: \\|{v}\\|\n" for v in _ABSOLUTE_VALUES)

# -- MyST (the existing docs/*.md pages) ----------------------------------------------------------
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# -- HTML -------------------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"flexcontrol {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
}
html_static_path: list[str] = []

# -- sphinx-gallery ---------------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples"),
    "gallery_dirs": str(HERE / "auto_examples"),
    "filename_pattern": r"/plot_",
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "remove_config_comments": True,
    "within_subsection_order": "gallery_order.ExampleOrder",
    "download_all_examples": False,
    "show_memory": False,
    "reset_modules": ("matplotlib",),
    "capture_repr": (),
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
}


# -- the API reference, from __all__ ----------------------------------------------------------------
def _public_modules():
    """Public packages and modules of flexcontrol that declare ``__all__``, in data-flow order.

    Returns
    -------
    list of (str, module)
        ``(dotted name, module)``: subpackages first (in the order of ``ORDER``, then the rest
        alphabetically), then the base-layer modules.
    """
    order = ["model", "sim", "linear", "design", "planning", "mpc", "identify", "export", "viz",
             "studies", "report", "cli"]
    packages, modules = [], []
    for info in pkgutil.iter_modules(flexcontrol.__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"flexcontrol.{info.name}")
        if not getattr(mod, "__all__", None):
            continue
        (packages if info.ispkg else modules).append((info.name, mod))
    rank = {n: i for i, n in enumerate(order)}
    packages.sort(key=lambda p: (rank.get(p[0], len(order)), p[0]))
    modules.sort()
    return [(f"flexcontrol.{n}", m) for n, m in packages], [(f"flexcontrol.{n}", m) for n, m in modules]


def _homes(pages):
    """Map ``id(object)`` of every listed name to the one page that documents it.

    Parameters
    ----------
    pages : list of (str, module)
        Candidate homes.

    Returns
    -------
    homes : dict
        ``id(obj) -> (page, name)``: the first page whose name prefixes ``obj.__module__``, else
        the first page that lists it.
    entries : dict
        ``page -> list of (name, documented_here)``, in ``__all__`` order.
    """
    listed: dict[int, list[tuple[str, str]]] = {}
    for page, mod in pages:
        for name in mod.__all__:
            obj = getattr(mod, name)
            listed.setdefault(id(obj), []).append((page, name))
    objs = {id(getattr(mod, n)): getattr(mod, n) for _, mod in pages for n in mod.__all__}
    homes = {}
    for key, places in listed.items():
        where = getattr(objs[key], "__module__", None) or ""
        native = [p for p in places if where == p[0] or where.startswith(p[0] + ".")]
        homes[key] = (native or places)[0]
    entries = {page: [(n, homes[id(getattr(mod, n))] == (page, n)) for n in mod.__all__]
               for page, mod in pages}
    return homes, entries


def _title(text: str) -> str:
    return f"{text}\n{'=' * len(text)}\n"


def _table(items: list[str], *, toctree: bool) -> str:
    if not items:
        return ""
    head = ".. autosummary::\n"
    if toctree:
        head += "   :toctree: generated\n"
    head += "   :nosignatures:\n\n"
    return head + "".join(f"   {i}\n" for i in items) + "\n"


def _page(page: str, mod, entries, homes) -> str:
    """The reST of one package's or module's reference page."""
    here = [n for n, own in entries if own]
    elsewhere = [f"~{homes[id(getattr(mod, n))][0]}.{homes[id(getattr(mod, n))][1]}"
                 for n, own in entries if not own]
    text = _title(f"``{page}``")
    text += f"\n.. automodule:: {page}\n   :no-members:\n\n.. currentmodule:: {page}\n\n"
    text += _table(here, toctree=True)
    if elsewhere:
        text += "Also exported here (documented at their home):\n\n" + _table(elsewhere, toctree=False)
    return text


def _top_page(homes) -> str:
    """The reST of the ``flexcontrol`` page: every name of ``flexcontrol.__all__``."""
    linked, own = [], []
    for name in flexcontrol.__all__:
        if name.startswith("_"):
            continue
        home = homes.get(id(getattr(flexcontrol, name)))
        if home and home[1] == name:
            linked.append(f"~{home[0].removeprefix('flexcontrol.')}.{name}")
        else:
            own.append(name)
    text = _title("``flexcontrol``")
    text += ("\n.. automodule:: flexcontrol\n   :no-members:\n\n.. currentmodule:: flexcontrol\n\n"
             "The names of the top-level namespace, ``import flexcontrol as fc``. Each is documented "
             "at its home package.\n\n")
    text += _table(linked, toctree=False)
    if own:
        text += "Aliases of the top-level namespace:\n\n" + _table(own, toctree=True)
    return text


def _index(packages, modules) -> str:
    text = _title("API reference")
    text += ("\nGenerated at every build from the ``__all__`` lists of :mod:`flexcontrol`, its "
             "subpackages and its base-layer modules; units are SI throughout.\n\n")
    text += ".. toctree::\n   :maxdepth: 1\n   :caption: Packages\n\n   flexcontrol\n"
    text += "".join(f"   {p}\n" for p, _ in packages)
    text += "\n.. toctree::\n   :maxdepth: 1\n   :caption: Base layer\n\n"
    text += "".join(f"   {p}\n" for p, _ in modules) + "\n"
    return text


def _write(path: Path, text: str) -> None:
    """Write ``text`` unless the file already holds it (keeps incremental builds incremental)."""
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def generate_api() -> None:
    """Write ``docs/api/*.rst`` from the ``__all__`` lists and delete pages of removed names."""
    packages, modules = _public_modules()
    pages = packages + modules
    homes, entries = _homes(pages)
    API.mkdir(exist_ok=True)
    GENERATED.mkdir(exist_ok=True)
    files = {"index.rst": _index(packages, modules), "flexcontrol.rst": _top_page(homes)}
    for page, mod in pages:
        files[f"{page}.rst"] = _page(page, mod, entries[page], homes)
    for name, text in files.items():
        _write(API / name, text)
    for stale in API.glob("*.rst"):
        if stale.name not in files:
            stale.unlink()
    wanted = {f"{page}.{n}.rst" for page, _ in pages for n, own in entries[page] if own}
    wanted |= {f"flexcontrol.{n}.rst" for n in flexcontrol.__all__
               if not n.startswith("_") and homes.get(id(getattr(flexcontrol, n)), (None, None))[1] != n}
    for stub in GENERATED.glob("*.rst"):
        if stub.name not in wanted:
            stub.unlink()


def _data_docstring(app, what, name, obj, options, lines):
    """Give a re-exported constant the ``#:`` comment of the module that defines it.

    autodoc looks for a constant's comment in the module it documents it under (the package);
    re-exported through a package's lazy ``__all__``, the comment is in a submodule, and without
    this hook autodoc would show the docstring of the value's type (``dict``, ``tuple``).
    """
    if what != "data":
        return
    package, _, attr = name.rpartition(".")
    for modname, mod in sorted(sys.modules.items()):
        if not modname.startswith(package + ".") or getattr(mod, attr, None) is not obj:
            continue
        try:
            comment = ModuleAnalyzer.for_module(modname).find_attr_docs().get(("", attr))
        except PycodeError:
            continue
        if comment:
            lines[:] = list(comment)
            return
    if lines and type(obj).__doc__ and lines[0].strip() == type(obj).__doc__.strip().splitlines()[0].strip():
        lines[:] = []


def setup(app):
    app.connect("autodoc-process-docstring", _data_docstring)


generate_api()
