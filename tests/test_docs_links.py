"""The README and docs/*.md point at files that exist: every relative Markdown link, and every
repository path quoted in backticks (``tests/...``, ``flexcontrol/...``, ``studies/...``,
``docs/...``, ``benchmarks/...``, ``reports/...``, from the repository's root; ``../...``, from
the document's folder), with ``FILE::NAME`` naming a function or class defined in FILE. Nothing
may point outside the repository."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Paths the documents name that commands write, not files of the repository.
GENERATED = {"reports/report.pdf": "the report 'flexcontrol report' writes"}

FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.M | re.S)
CODE_SPAN = re.compile(r"(?<!`)`(?!`)((?:(?!\n\s*\n)[^`])+)`(?!`)")
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'(][^)]*)?\)")
REFERENCE_LINK = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$", re.M)
REPO_PATH = re.compile(r"(?<![\w./~-])((?:tests|flexcontrol|studies|docs|benchmarks|reports)/[\w./*-]*(?:::\w+)?"
                       r"|\.\./[\w./*-]+)")
EXTERNAL = re.compile(r"^(?:[a-z][a-z0-9+.-]*:|//|#)", re.I)


def _line(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _blank(match) -> str:
    """A fenced block or code span replaced by spaces (line numbers kept)."""
    return re.sub(r"[^\n]", " ", match.group(0))


def _links(doc: Path):
    text = CODE_SPAN.sub(_blank, FENCE.sub(_blank, doc.read_text()))
    for rx in (INLINE_LINK, REFERENCE_LINK):
        for m in rx.finditer(text):
            yield _line(text, m.start()), m.group(1)


def _quoted_paths(doc: Path):
    text = FENCE.sub(_blank, doc.read_text())
    for span in CODE_SPAN.finditer(text):
        for m in REPO_PATH.finditer(span.group(1)):
            yield _line(text, span.start()), m.group(1).rstrip(".,:;")


def _ids(items):
    return [f"{doc.relative_to(ROOT)}:{line}:{target}" for doc, line, target in items]


LINKS = [(doc, line, target) for doc in DOCS for line, target in _links(doc)]
PATHS = [(doc, line, path) for doc in DOCS for line, path in _quoted_paths(doc)]


def test_the_documents_are_scanned():
    assert {d.name for d in DOCS} >= {"README.md", "model.md", "errata.md", "fmu.md"}
    assert len(LINKS) >= 3 and len(PATHS) >= 10


@pytest.mark.parametrize("doc,line,target", LINKS, ids=_ids(LINKS))
def test_relative_links_point_at_files_of_the_repository(doc, line, target):
    if EXTERNAL.match(target):
        return
    path = (doc.parent / target.split("#", 1)[0]).resolve()
    where = f"{doc.relative_to(ROOT)}:{line} links {target!r}"
    assert path.is_relative_to(ROOT), f"{where}, outside the repository"
    assert path.exists(), f"{where}, which does not exist"


@pytest.mark.parametrize("doc,line,quoted", PATHS, ids=_ids(PATHS))
def test_quoted_repository_paths_exist(doc, line, quoted):
    path, _, name = quoted.partition("::")
    where = f"{doc.relative_to(ROOT)}:{line} names `{quoted}`"
    if path.startswith("../"):
        full = (doc.parent / path).resolve()
        assert full.is_relative_to(ROOT), f"{where}, outside the repository"
        path = full.relative_to(ROOT).as_posix()
    if path in GENERATED:
        return
    if re.search(r"\b[A-Z][A-Z_]+\b", path):  # a placeholder such as studies/NAME.py
        return
    if "*" in path:
        assert list(ROOT.glob(path)), f"{where}, which matches no file"
        return
    assert (ROOT / path).exists(), f"{where}, which does not exist"
    if name:
        source = (ROOT / path).read_text()
        assert re.search(rf"^\s*(?:async\s+)?(?:def|class)\s+{re.escape(name)}\b", source, re.M), (
            f"{where}: {path} defines no {name}")
