"""The README is a front page: short, with the two commands a newcomer runs, and links that resolve.

The long material lives in the documentation site (docs/, built by Sphinx); the README keeps
what flexjoint is, the quick start's two commands exactly as CI runs them, a short tour and links.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 250
#: the quick start's commands, verbatim: the first is the main job, the second what .ci/run runs
REPRODUCE = "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/flexjoint reproduce"
TESTS = 'python3 -m venv .venv && .venv/bin/pip install -q -e ".[test]" && .venv/bin/python -m pytest'


def _bash_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", text, flags=re.DOTALL)]


def test_readme_is_a_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines; the front page keeps ≤ {MAX_LINES}"


def test_readme_has_the_two_commands_as_their_own_blocks():
    blocks = _bash_blocks(README.read_text(encoding="utf-8"))
    assert REPRODUCE in blocks, "the quick start's install + `flexjoint reproduce` command is missing or changed"
    assert TESTS in blocks, "the quick start's install + tests command is missing or changed"


def test_ci_runs_the_readme_test_command():
    assert TESTS.split("&& ", 1)[1] in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def test_readme_links_resolve():
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    local = [t.split("#", 1)[0] for t in targets if not re.match(r"[a-z]+://", t)]
    assert local, "the front page links into the documentation"
    missing = [t for t in local if t and not (ROOT / t).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"
