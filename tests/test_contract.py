"""The repository owns its contract: nothing in it cites a file outside it, and every citation of
docs/CONVENTIONS.md names a section that exists there."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT_SUFFIXES = {".py", ".md", ".toml", ".sh", ".yaml", ".yml", ".cfg", ".in", ".txt"}
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", ".hypothesis", "build", "dist"}
OUTSIDE = re.compile(r"\.\./shared|DESIGN\.md|PERFORMANCE\.md|/work/")


def _repository_text_files() -> list[Path]:
    files = []
    for path in ROOT.rglob("*"):
        parts = set(path.relative_to(ROOT).parts)
        if path.is_file() and path.suffix in TEXT_SUFFIXES and not parts & SKIP_DIRS \
                and not any(p.endswith(".egg-info") for p in parts):
            files.append(path)
    return files


def test_no_file_cites_a_path_outside_the_repository():
    this_file = Path(__file__).resolve()
    offenders = [
        f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}"
        for path in _repository_text_files() if path.resolve() != this_file
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
        if OUTSIDE.search(line)
    ]
    assert not offenders, "\n".join(offenders)


def test_every_cited_conventions_section_exists():
    conventions = (ROOT / "docs" / "CONVENTIONS.md").read_text()
    sections = {int(n) for n in re.findall(r"^## (\d+)\. ", conventions, flags=re.M)}
    assert sections >= set(range(1, 11)), sections
    cited = re.compile(r"CONVENTIONS\.md sections? (\d+)(?:\s*(?:-|,|and)\s*(\d+))?")
    missing = [
        f"{path.relative_to(ROOT)}: section {n}"
        for path in _repository_text_files()
        for match in cited.finditer(path.read_text(errors="replace"))
        for n in filter(None, match.groups()) if int(n) not in sections
    ]
    assert not missing, missing
    assert len(list(cited.finditer((ROOT / "towerkit" / "camera" / "model.py").read_text()))) >= 1
