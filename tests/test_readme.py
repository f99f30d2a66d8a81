"""The Python snippets of README and of docs/guide.md run as written: each in a fresh namespace, in its
own directory."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = (ROOT / "README.md", ROOT / "docs" / "guide.md")


def _snippets(page: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.M | re.S)


SNIPPETS = [code for page in PAGES for code in _snippets(page)]


def test_the_readme_has_its_snippets():
    assert any("NpcGroup.from_default_policy()" in s for s in _snippets(PAGES[0]))  # README's first
    assert len(SNIPPETS) >= 5


def test_the_readme_reads_in_ten_minutes_and_links_what_it_leaves_out():
    """README: what it is, the two commands, a picture, a line per feature, links (at 200 words a
    minute, ten minutes); the rest is in docs/guide.md, the figures in docs/results.md."""
    readme = PAGES[0].read_text(encoding="utf-8")
    assert len(readme.split()) <= 2000
    for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme):
        assert (ROOT / link).exists(), link
    guide = PAGES[1].read_text(encoding="utf-8")
    anchors = {
        re.sub(r"[^a-z0-9 -]", "", h.strip().lower()).replace(" ", "-")
        for h in re.findall(r"^#+ (.*)$", guide, re.M)
    }
    for anchor in re.findall(r"\]\(docs/guide\.md#([^)]+)\)", readme):
        assert anchor in anchors, anchor
    assert "docs/results.md" in readme and "docs/guide.md" in readme


@pytest.mark.parametrize("code", SNIPPETS, ids=[f"snippet{i}" for i in range(len(SNIPPETS))])
def test_a_readme_snippet_runs_as_written(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "readme"}
    exec(compile(code, "README.md", "exec"), namespace)  # the README's own code
    names = set(namespace)
    if "group" in names and "npc" in names:  # an NPC was added: the group knows it
        group, npc = namespace["group"], namespace["npc"]
        assert npc in group.ids
    if "obs" in names:  # the gymnasium snippet: the shapes its comment gives
        said = re.search(r'"visual": (\(.*?\)), "linear": (\(.*?\))', code)
        obs = namespace["obs"]
        assert str(obs["visual"].shape) == said[1] and str(obs["linear"].shape) == said[2], said
    if "out" in names and "frame" in names and "c" in names:  # the game loop ran and moved the NPC
        start = namespace["corners"][0]
        feet = namespace["feet"]
        assert ((feet[0] - start[0]) ** 2 + (feet[1] - start[1]) ** 2) ** 0.5 > 1.0, feet
