"""``make docs``'s filling of the pages' quoted outputs (the runs themselves are what the suite's
mission tests check the pages against)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "regenerate.py"
spec = importlib.util.spec_from_file_location("regenerate", SCRIPT)
regenerate = importlib.util.module_from_spec(spec)
sys.modules["regenerate"] = regenerate   # a dataclass's module must be importable by name
spec.loader.exec_module(regenerate)


PAGE = """# A page

Before.

<!-- make docs: paper-run -->
```
stale output
```
<!-- /make docs -->

Between.

<!-- make docs: paper-replay -->
<!-- /make docs -->
After.
"""


def test_each_marked_block_gets_its_output_and_nothing_else_changes():
    outputs = {"paper-run": regenerate.Output(("coopnav", "run"), "line 1\nline 2\n"),
               "paper-replay": regenerate.Output(("coopnav", "replay", "x.mcap"), "success yes",
                                                 show_command=True)}
    used: set[str] = set()
    page = regenerate.fill(PAGE, outputs, used)
    assert used == {"paper-run", "paper-replay"}
    assert "stale output" not in page
    assert "<!-- make docs: paper-run -->\n```\nline 1\nline 2\n```\n<!-- /make docs -->" in page
    assert "```\n$ coopnav replay x.mcap\nsuccess yes\n```\n<!-- /make docs -->\nAfter." in page
    assert page.startswith("# A page\n\nBefore.\n") and "\nBetween.\n" in page
    assert regenerate.fill(page, outputs, set()) == page   # filling again changes nothing


def test_a_block_no_command_makes_is_an_error():
    with pytest.raises(regenerate.DocsError, match="a block 'paper-replay' that no command"):
        regenerate.fill(PAGE, {"paper-run": regenerate.Output(("coopnav",), "x")}, set())


def test_every_block_on_the_pages_is_one_the_script_makes():
    names = set()
    for page in regenerate.PAGES:
        names |= {m.group("name") for m in regenerate.BLOCK.finditer(page.read_text())}
    assert names == {"paper-run", "paper-replay", "paper-replay-at-goal-2", "targets-run",
                     "targets-replay", "demo"}
