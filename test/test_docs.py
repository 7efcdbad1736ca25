"""The house rules of the repository (issue 19): the design the code cites is in the
checkout, nothing points outside it, the README stays a map, and a choice is named in
one place (the topic and optimizer names are not scattered as string literals)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CITATION = re.compile(r"design sections? (\d+)(?:(?:-| and )(\d+))?", re.I)
HEADING = re.compile(r"^## (\d+)\. ", re.M)


def _sources(*suffixes: str) -> list[Path]:
    files = [p for p in (ROOT / "src").rglob("*") if p.suffix in suffixes]
    return [p for p in files if "__pycache__" not in p.parts]


def _runtime_sources() -> list[Path]:
    return [p for p in _sources(".py") if "test" not in p.relative_to(ROOT / "src").parts]


def test_every_design_section_the_code_cites_is_a_heading_of_docs_design() -> None:
    headings = {int(n) for n in HEADING.findall((ROOT / "docs" / "design.md").read_text())}
    cited: dict[int, list[str]] = {}
    for path in [*_sources(".py"), *ROOT.joinpath("test").glob("*.py"), ROOT / "conftest.py"]:
        text = " ".join(path.read_text().split())  # citations wrapped over lines too
        for first, last in CITATION.findall(text):
            for number in range(int(first), int(last or first) + 1):
                cited.setdefault(number, []).append(str(path.relative_to(ROOT)))
    assert cited, "no citation found: the pattern is broken"
    missing = {n: files[:3] for n, files in cited.items() if n not in headings}
    assert not missing, f"cited design sections without a heading in docs/design.md: {missing}"


def test_nothing_in_the_repository_points_outside_it() -> None:
    files = [
        *_sources(".py", ".md", ".yaml", ".cfg", ".xml", ".txt"),
        *ROOT.joinpath("test").glob("*.py"),
        *ROOT.joinpath("docs").glob("*.md"),
        ROOT / "README.md",
        ROOT / "Makefile",
        ROOT / "conftest.py",
        ROOT / ".ci" / "run",
    ]
    this_file = Path(__file__).resolve()
    outside = [
        str(p.relative_to(ROOT))
        for p in files
        if p.resolve() != this_file
        and re.search(r"\.\./shared|DESIGN\.md|STYLE\.md", p.read_text())
    ]
    assert not outside, f"these point outside the repository: {outside}"


def test_the_readme_is_a_map_of_at_most_300_lines_whose_links_resolve() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 300
    links = re.findall(r"\]\(([^)#]+)\)", readme)
    assert links, "the README links into docs/"
    assert [link for link in links if not (ROOT / link).exists()] == []


@pytest.mark.parametrize("name", ["longitudinal_plan", "lane_model", "accel", "cmaes"])
def test_a_choice_is_named_in_one_place(name: str) -> None:
    """At most 3 quoted literals of each name outside test folders (the topic table, the
    optimizer's settings class and what must say the word itself)."""
    literal = re.compile(rf"[\"']{name}[\"']")
    hits = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in _runtime_sources()
        for n, line in enumerate(p.read_text().splitlines(), 1)
        for _ in literal.findall(line)
    ]
    assert len(hits) <= 3, hits
