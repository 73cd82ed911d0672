"""The code, the block library, the pipelines and the tests say what they mean: no section-sign pointers,
no work-item ("issue N") tags and no names of documents that are not in this repository (a reader has only
the repository; the pages under ``docs/`` are where a sentence may point)."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
FOLDERS = ("arlo_dag", "stages", "pipelines", "tests", "benchmarks")
VENDORED = {"tests/compat/arlo_plotter.py"}  # ARLO's own script, kept as it is
POINTER = re.compile("\u00a7" + r"|\b[Ii]ssues? #?\d+\b|ARLO_" + "REFERENCE|DESIGN" + r"\.md")


def test_no_file_points_outside_the_repository():
    found = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*")):
            rel = path.relative_to(ROOT).as_posix()
            if path.suffix not in (".py", ".md", ".yml", ".yaml", ".toml") or "__pycache__" in path.parts \
                    or rel in VENDORED:
                continue
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if POINTER.search(line):
                    found.append(f"{rel}:{number}: {line.strip()[:100]}")
    assert not found, "\n".join(found)
