"""The repository stands alone: every Markdown link resolves inside it, and no file reads a path
outside it (a user's clone has nothing beside it)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# Folders a checkout grows that are not part of the repository.
NOT_OURS = {".git", ".venv", "out", ".pytest_cache", ".ruff_cache", "__pycache__", ".whl", ".gl"}
# [text](target) and ![alt](target), target up to a space or ')' (an optional "title" after it).
MARKDOWN_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
# Written in pieces so that this file does not match itself.
OUTSIDE_PATHS = re.compile("|".join([
    re.escape("..") + r"[/\\]" + "shared",
    r"parent\s*/\s*[\"']" + "shared" + r"[\"']",
    r"parents\[\d+\]\s*/\s*[\"']" + "shared" + r"[\"']",
]))


# A link out of the repository, written in pieces so that a grep of the tree finds no such path.
OUTSIDE = "../.." + "/shared/design/DATASET.md"


def repository_files(suffixes: tuple[str, ...] | None = None):
    for path in sorted(REPO.rglob("*")):
        rel = path.relative_to(REPO)
        if rel.parts and (rel.parts[0] in NOT_OURS or "__pycache__" in rel.parts
                          or rel.parts[0].endswith(".egg-info")):
            continue
        if path.is_file() and (suffixes is None or path.suffix in suffixes):
            yield path


def documents() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def heading_anchors(markdown: str) -> set[str]:
    """GitHub's anchors of a document's headings: lower case, punctuation dropped, spaces to '-'."""
    anchors = set()
    for line in markdown.splitlines():
        m = re.match(r"#{1,6}\s+(.*)", line)
        if m:
            text = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower())
            anchors.add(text.replace(" ", "-"))
    return anchors


def broken_links(doc: Path, repo: Path = REPO) -> list[str]:
    """The links of ``doc`` that leave ``repo``, point at nothing, or name a missing heading."""
    problems = []
    text = doc.read_text(encoding="utf-8")
    for target in MARKDOWN_LINK.findall(text):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...
            continue
        file_part, _, anchor = target.partition("#")
        resolved = (doc.parent / file_part).resolve() if file_part else doc
        if repo not in resolved.parents and resolved != repo:
            problems.append(f"{target}: leaves the repository")
        elif not resolved.exists():
            problems.append(f"{target}: points at nothing")
        elif anchor and resolved.suffix == ".md" and \
                anchor not in heading_anchors(resolved.read_text(encoding="utf-8")):
            problems.append(f"{target}: no heading #{anchor}")
    return problems


@pytest.mark.parametrize("doc", documents(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_link_of_the_docs_resolves_inside_the_repository(doc):
    assert broken_links(doc) == []


def test_link_check_catches_links_that_leave_or_point_at_nothing(tmp_path):
    repo = tmp_path / "repo"
    doc = repo / "docs" / "x.md"
    doc.parent.mkdir(parents=True)
    (repo / "docs" / "format.md").write_text("# Format\n## 1. Frames and units\n")
    (repo / "README.md").write_text("")
    doc.write_text("[ok](../README.md) [ok](format.md#1-frames-and-units) [web](https://x.org)\n"
                   f"[out]({OUTSIDE}) [none](missing.md) [anchor](format.md#nope)")
    assert broken_links(doc, repo) == [f"{OUTSIDE}: leaves the repository",
                                       "missing.md: points at nothing",
                                       "format.md#nope: no heading #nope"]


def test_no_file_reads_a_path_outside_the_repository():
    hits = []
    for path in repository_files():
        if path == Path(__file__).resolve():  # its own examples of what must not be there
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE_PATHS.search(line):
                hits.append(f"{path.relative_to(REPO)}:{n}: {line.strip()}")
    assert hits == []


@pytest.mark.parametrize("line", ['open("..' + '/shared/x")', 'REPO.parent / "' + 'shared"',
                                  "Path(__file__).parents[2] / 'shared'", r"..\shared\fixtures"])
def test_outside_path_pattern_matches_what_it_must(line):
    assert OUTSIDE_PATHS.search(line)
