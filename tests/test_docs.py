"""The documentation a newcomer reads: every relative link and picture resolves to a file of the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md"), ROOT / "addon" / "README.md",
                ROOT / "blend_examples" / "README.md"])

#: [text](target) and ![alt](target); the target up to whitespace or ")".
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _relative_links(page: Path) -> list[str]:
    text = page.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks hold commands, not links
    return [t for t in _LINK.findall(text) if not re.match(r"[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    missing = []
    for target in _relative_links(page):
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            missing.append(target)
    assert not missing, f"{page.relative_to(ROOT)} links to files that do not exist: {missing}"


def test_every_docs_page_is_reachable_from_the_readme():
    """A page no one links to is a page no one reads: README links every docs/*.md (directly or via a page it links)."""
    reached, todo = set(), [ROOT / "README.md"]
    while todo:
        page = todo.pop()
        if page in reached or page.suffix != ".md" or not page.exists():
            continue
        reached.add(page)
        todo += [(page.parent / t.split("#", 1)[0]).resolve() for t in _relative_links(page)]
    unreached = [p.name for p in (ROOT / "docs").glob("*.md") if p.resolve() not in reached]
    assert not unreached, f"docs pages that README.md does not lead to: {unreached}"


def test_the_link_pattern_finds_links():
    """The checker itself: a link and a picture are found, URLs and anchors are not checked."""
    page = ROOT / "README.md"
    links = _relative_links(page)
    assert "docs/install.md" in links and any(t.endswith(".jpg") or t.endswith(".png") for t in links)
