"""The documented installs provide what the package needs (issue 13: the shipped scenarios are
YAML, and ``pip install -e ".[plot,render]"``, the quick start, had no PyYAML)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
EXTRAS = PROJECT["optional-dependencies"]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _names(reqs):
    return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower() for r in reqs}


def _documented_installs():
    out = []
    for doc in DOCS:
        for extras in re.findall(r'pip install -e "\.\[([^\]]*)\]"', doc.read_text()):
            out.append((doc.name, tuple(e.strip() for e in extras.split(","))))
    return out


def test_pyyaml_is_a_core_dependency():
    assert "pyyaml" in _names(PROJECT["dependencies"])


@pytest.mark.parametrize("doc, extras", _documented_installs(), ids=str)
def test_every_documented_install_names_existing_extras_and_reads_yaml(doc, extras):
    assert set(extras) <= set(EXTRAS), (doc, extras)
    installed = _names(PROJECT["dependencies"]).union(*(_names(EXTRAS[e]) for e in extras))
    assert "pyyaml" in installed


def test_install_hints_in_the_code_name_existing_extras():
    hints = set()
    for path in [*ROOT.glob("carformation_env/**/*.py"), *ROOT.glob("baselines/*.py"),
                 *ROOT.glob("training/*.py")]:
        for extras in re.findall(r"carformation-env\[([a-z,]+)\]", path.read_text()):
            hints.update(extras.split(","))
    assert hints and hints <= set(EXTRAS), hints - set(EXTRAS)


def test_loading_yaml_has_no_missing_pyyaml_path():
    src = (ROOT / "carformation_env" / "envs" / "config.py").read_text()
    assert "ImportError" not in src  # PyYAML is always there: no second code path
