"""The repository stands alone: a fresh clone has everything its tests, benchmarks, demo and
documentation refer to.

Nothing may point outside the repository (at a `shared/` directory beside the clone, or at a
path on the machine the project was developed on), and every `docs/<page>.md §N` citation —
in the code, the tests, the README or the docs themselves — must name a page and a section
heading that exist. A bare `§N` cites the one docs page its file names (a file that names no page,
or several, must write the page out).
"""

from __future__ import annotations

import re
import subprocess
from functools import cache
from pathlib import Path

import pytest

from tests.planners.golden import GOLDEN

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: (a literal every match contains, for speed; the pattern; what the match points at)
OUTSIDE = [
    ("shared", re.compile(r"\.\./+shared\b"), "a directory beside the repository"),
    (
        "shared",
        re.compile(r"(?<![\w.-])shared/+(?:data|specs|notes|hooks|DESIGN\.md)"),
        "the development workspace's shared directory",
    ),
    (
        "shared",
        re.compile(r"""["']shared["']\s*/|/\s*["']shared["']"""),
        "a path built on a 'shared' directory",
    ),
    ("specs/", re.compile(r"\bspecs/\w+\.md"), "the old specification files (now docs/)"),
    ("DESIGN", re.compile(r"\bDESIGN\.md\b"), "the old design document (now docs/design.md)"),
    (
        "dwa.md",
        re.compile(r"(?<![\w./-])dwa\.md\b"),
        "the old DWA page (now docs/dwa_local_planner.md)",
    ),
    ("spec §", re.compile(r"\bspec §"), "an unnamed specification (cite docs/<page>.md §N)"),
    ("/work/", re.compile(r"(?<![\w.])/work/"), "a path on the development machine"),
]
DOC_PAGE = re.compile(r"\bdocs/([\w-]+\.md)")
#: `docs/page.md §N`, `docs/page.md` §N (README style) or a bare §N
CITATION = re.compile(r"(?:\bdocs/([\w-]+\.md)`?\s*)?§\s*(\d+(?:\.\d+)*)")
HEADING = re.compile(r"^#{1,6}\s+(\d+(?:\.\d+)*)[.\s]", re.MULTILINE)


#: what a checkout holds besides the repository's own files (.gitignore's folders, and git's)
NOT_THE_REPOSITORY = {".git", ".venv", "runs", "build", "dist", "__pycache__", ".pytest_cache",
                      ".mypy_cache", ".ruff_cache"}


@cache
def repository_files() -> tuple[Path, ...]:
    """What a clone holds: the tracked files and the new ones not ignored (so that a file is
    checked before it is committed); outside a git checkout (an unpacked archive), every file
    but the ignored folders'."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            capture_output=True, check=True, timeout=60,
        ).stdout
        paths = [ROOT / name for name in out.decode().split("\0") if name]
    except (OSError, subprocess.CalledProcessError):
        paths = [p for p in ROOT.rglob("*")
                 if not any(part in NOT_THE_REPOSITORY or part.endswith(".egg-info")
                            for part in p.relative_to(ROOT).parts)]
    return tuple(sorted(p for p in paths if p.is_file()))


@cache
def text_of(path: Path) -> str | None:
    """The file's text, or None for a binary file."""
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def text_files() -> list[tuple[Path, str]]:
    """Every text file of the repository but this one, whose examples are there to be caught."""
    here = Path(__file__).resolve()
    return [(p, t) for p in repository_files() if p != here and (t := text_of(p)) is not None]


def outside_references(text: str) -> list[str]:
    """Each reference in `text` to something outside the repository, with why it is one."""
    found = []
    for needle, pattern, why in OUTSIDE:
        if needle not in text:
            continue
        for m in pattern.finditer(text):
            line_no = text.count("\n", 0, m.start()) + 1
            found.append(f"line {line_no}: {m.group(0)!r} ({why})")
    return found


@cache
def sections(page: str) -> frozenset[str]:
    path = DOCS / page
    return frozenset(HEADING.findall(path.read_text())) if path.is_file() else frozenset()


def citation_problems(path: Path, text: str) -> list[str]:
    """Every docs page `text` names that does not exist, and every § citation that names no
    existing section heading."""
    if "§" not in text and "docs/" not in text:
        return []
    problems = []
    pages = set(DOC_PAGE.findall(text))
    for page in sorted(pages):
        if not (DOCS / page).is_file():
            problems.append(f"docs/{page} does not exist")
    own = path.name if path.parent == DOCS else None
    for m in CITATION.finditer(text):
        line_no = text.count("\n", 0, m.start()) + 1
        page, section = m.group(1), m.group(2)
        if page is None:
            if own is not None:
                page = own
            elif len(pages) == 1:
                page = next(iter(pages))
            else:
                problems.append(
                    f"line {line_no}: §{section} names no page (write docs/<page>.md §{section})"
                )
                continue
        if (DOCS / page).is_file() and section not in sections(page):
            problems.append(f"line {line_no}: docs/{page} has no section {section}")
    return problems


def test_nothing_points_outside_the_repository() -> None:
    bad = {
        str(p.relative_to(ROOT)): refs
        for p, text in text_files()
        if (refs := outside_references(text))
    }
    assert not bad, bad


def test_every_docs_citation_names_an_existing_section() -> None:
    bad = {
        str(p.relative_to(ROOT)): probs
        for p, text in text_files()
        if (probs := citation_problems(p, text))
    }
    assert not bad, bad


def test_the_golden_answers_live_in_the_repository() -> None:
    assert GOLDEN.resolve().is_relative_to(ROOT)
    for name in ("trajectory_planner.jsonl", "dwa_local_planner.jsonl", "README.md",
                 "sequences/trajectory_planner.jsonl", "sequences/dwa_local_planner.jsonl",
                 "sequences/README.md"):
        assert (GOLDEN / name) in repository_files(), name


# The checks themselves, on made-up text: they must catch what they are for.
@pytest.mark.parametrize(
    "line",
    [
        "GOLDEN = Path(__file__).parents[3] / 'shared' / 'data'",
        'ROOT / "shared"',
        "see ../shared/",
        "answers in `shared/data/planner_golden/`",
        "It follows `specs/trajectory_planner.md`",
        "the project's DESIGN.md",
        "(spec §7)",
        "mapped as dwa.md §8",
        "open('/work/main/configs/x.yaml')",
    ],
)
def test_an_outside_reference_is_caught(line: str) -> None:
    assert outside_references(line)


@pytest.mark.parametrize(
    "line",
    ["the shared piece of both planners", "tests/data/planner_golden/README.md", "a spec of the robot"],
)
def test_ordinary_words_are_not_references(line: str) -> None:
    assert not outside_references(line)


def test_a_citation_of_a_missing_section_or_page_is_caught(tmp_path: Path) -> None:
    source = tmp_path / "module.py"
    assert citation_problems(source, "(docs/trajectory_planner.md §7)") == []
    assert citation_problems(source, "(docs/trajectory_planner.md §13)")
    assert citation_problems(source, "(docs/no_such_page.md)")
    # a bare § cites the file's one page ...
    assert citation_problems(source, "docs/dwa_local_planner.md, then §3.3 and §4.4") == []
    assert citation_problems(source, "docs/dwa_local_planner.md, then §3.9")
    # ... and is ambiguous with two pages or none
    assert citation_problems(source, "docs/dwa_local_planner.md docs/design.md §1, and §2")
    assert citation_problems(source, "as §7 says")
    # inside the docs a bare § cites the page itself
    assert citation_problems(DOCS / "design.md", "see §8") == []
    assert citation_problems(DOCS / "design.md", "see §9")
