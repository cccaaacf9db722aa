"""The repository stands alone: no pointer to files a user does not have, and every
``docs/*.md`` (or ``docs/*.png``/``.csv``) named anywhere exists."""
import re
import subprocess

import pytest


def _tracked(root):
    try:
        out = subprocess.run(["git", "ls-files"], cwd=root, capture_output=True, text=True,
                             check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [root / f for f in out if not f.startswith(".ci/") and (root / f).is_file()]


def _texts(root):
    for path in _tracked(root):
        if path.suffix in {".py", ".md", ".toml", ".lmp", ".txt", ".cfg"}:
            yield path, path.read_text(errors="replace")


def test_no_pointer_outside_the_repository(root):
    bad = [f"{p.relative_to(root)}:{n}" for p, text in _texts(root)
           for n, line in enumerate(text.splitlines(), 1)
           if re.search(r"\.\./shared|shared/spec|lammps-notes", line)
           and p.name != "test_docs.py"]
    assert bad == []


def test_every_named_document_exists(root):
    named = {(p.relative_to(root), m) for p, text in _texts(root)
             for m in re.findall(r"docs/[A-Za-z0-9_\-]+\.(?:md|png|csv)", text)}
    assert named, "no document is named anywhere: the pattern is broken"
    missing = sorted(f"{where}: {doc}" for where, doc in named if not (root / doc).is_file())
    assert missing == []


def test_method_document_cites_the_paper(root):
    text = (root / "docs" / "method.md").read_text()
    for part in ("Zhang, K., Zhang, S., Teng, J. & Sheng, D. (2018)",
                 "Chinese Journal of Geotechnical Engineering", "40**(4), 743–751",
                 "10.11779/CJGE201804019"):
        assert part in text
