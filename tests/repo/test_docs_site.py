"""The documentation site builds with `mkdocs build --strict`, and the project's documents hold no
pointers into documents that are not in this repository."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# the pages a newcomer needs, as the built site names them
MAIN_PAGES = ["index.html", "getting-started/index.html", "concepts/blocks/index.html", "concepts/keys/index.html",
              "concepts/store/index.html", "concepts/budgets/index.html", "concepts/tuners/index.html",
              "concepts/automatic/index.html", "cache/index.html", "store-format/index.html",
              "howto/write-a-block/index.html", "howto/swap-a-block/index.html", "clusters/index.html",
              "howto/from-arlo/index.html", "cli/index.html", "reference/index.html", "reference/package/index.html",
              "compatibility/index.html", "benchmarks/index.html"]

# a section sign, an "issue N" tag, or a name of the documents that are not in this repository
FORBIDDEN = re.compile("\u00a7" + r"|\b[Ii]ssues? #?\d+|ARLO_" + "REFERENCE|DESIGN" + r"\.md")


def _documents():
    docs = sorted((ROOT / "docs").rglob("*.md"))
    return docs + [ROOT / name for name in ("README.md", "COMPATIBILITY.md", "CONTRIBUTING.md", "benchmarks/README.md")]


@pytest.mark.slow
def test_site_builds_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    pytest.importorskip("material")
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-5000:]
    missing = [page for page in MAIN_PAGES if not (site / page).is_file()]
    assert not missing, missing
    # the included root documents and the generated API are really there
    assert "Differences that apply everywhere" in (site / "compatibility/index.html").read_text(encoding="utf-8")
    assert "Summary against the targets" in (site / "benchmarks/index.html").read_text(encoding="utf-8")
    assert 'id="arlo_dag.engine.cache.Store"' in (site / "reference/store/index.html").read_text(encoding="utf-8")
    assert "A block is a class plus one pure stage function" in (
        site / "howto/write-a-block/index.html").read_text(encoding="utf-8")


def test_documents_hold_no_section_signs_issue_tags_or_missing_documents():
    found = []
    for path in _documents():
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if FORBIDDEN.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}")
    assert not found, "\n".join(found)


def test_package_reference_lists_every_public_name():
    import arlo_dag

    text = (ROOT / "docs/reference/package.md").read_text(encoding="utf-8")
    missing = [name for name in arlo_dag.__all__ if name != "__version__" and f"`{name}`" not in text]
    assert not missing, f"docs/reference/package.md does not list {missing}"


def test_every_page_is_in_the_nav():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = [p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")]
    missing = [page for page in pages if page not in config]
    assert not missing, f"mkdocs.yml's nav does not list {missing}"
