"""The docs stay true to the repo: every erratum is cited, every linked file exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
N_ERRATA = 22  # the numbered errata of the project's model-and-errata spec


def _deviation_table() -> str:
    text = (ROOT / "docs" / "model.md").read_text()
    start = text.index("## Deviations from the paper")
    return text[start:text.index("\n## ", start + 1)]


def test_every_erratum_is_cited_in_the_deviation_table():
    cited: set[int] = set()
    for line in _deviation_table().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 5 or not cells[0].isdigit():
            continue
        for a, b in re.findall(r"(\d+)(?:-(\d+))?", cells[3]):
            cited.update(range(int(a), int(b or a) + 1))
    assert set(range(1, N_ERRATA + 1)) <= cited, sorted(set(range(1, N_ERRATA + 1)) - cited)


def test_deviation_rows_are_numbered_consecutively():
    nums = [int(m) for m in re.findall(r"^\| (\d+) \|", _deviation_table(), flags=re.M)]
    assert nums == list(range(1, len(nums) + 1))


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_relative_links_and_images_exist(doc):
    text = doc.read_text()
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    missing = [t for t in targets if "://" not in t and not (doc.parent / t).exists()]
    assert not missing, missing
