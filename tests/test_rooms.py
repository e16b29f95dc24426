"""The rooms stay small enough to read: no module over 600 lines, no class over about 250, no two
modules that import each other (directly or through others), and every package's shell defines
its own subcommands, which the root in ``sitl.cli`` assembles. (Which room may import which, and
the order inside each room, are import-linter's contracts, run by ``make test`` before pytest.)

Run as a script (``python tests/test_rooms.py``) it prints the module circles, one per line, and
exits 1 if there is any."""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import grimp
import networkx as nx
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("vehicles", "fusion", "gcs", "sitl")
MAX_MODULE_LINES = 600
MAX_CLASS_LINES = 260  # "about 250"


def module_circles() -> list[list[str]]:
    """The circles of our modules' import graph: each strongly connected set of two or more
    modules that import each other, directly or through others, sorted. Imports under
    ``TYPE_CHECKING`` and inside functions count; a package's ``__init__`` importing its own
    modules (to re-export them) does not."""
    graph = grimp.build_graph(*PACKAGES, exclude_type_checking_imports=False)
    packages = {m for m in graph.modules if any(o.startswith(m + ".") for o in graph.modules)}
    imports = nx.DiGraph()
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            if imported.split(".")[0] not in PACKAGES:
                continue
            if module in packages and imported.startswith(module + "."):
                continue  # a package re-exporting its own modules
            imports.add_edge(module, imported)
    return sorted(sorted(c) for c in nx.strongly_connected_components(imports) if len(c) > 1)


def test_no_two_modules_import_each_other() -> None:
    assert module_circles() == []


def test_the_circle_check_finds_a_circle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check itself: two modules of a package that import each other, one of them only
    inside a function and the other only under TYPE_CHECKING, make one circle."""
    pkg = tmp_path / "roomy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from roomy import a, b\n")
    (pkg / "a.py").write_text("def f():\n    from roomy import b\n    return b\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from roomy.a import f\n")
    (pkg / "c.py").write_text("import roomy.a\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys.modules[__name__], "PACKAGES", ("roomy",))
    assert module_circles() == [["roomy.a", "roomy.b"]]


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(REPO)))
def test_a_module_and_its_classes_stay_readable(path: Path) -> None:
    source = path.read_text(encoding="utf-8")
    assert source.count("\n") <= MAX_MODULE_LINES
    too_long = [(node.name, node.end_lineno - node.lineno + 1)
                for node in ast.walk(ast.parse(source)) if isinstance(node, ast.ClassDef)
                and node.end_lineno - node.lineno + 1 > MAX_CLASS_LINES]
    assert too_long == []


def test_every_subcommand_comes_from_the_shell_of_the_package_that_owns_it() -> None:
    from sitl.cli import SHELLS, build_parser

    owners = {"sitl": "sitl.vehicle.cli", "fusion": "fusion.cli", "gcs": "gcs.station.cli",
              "record": "gcs.log.cli", "replay": "gcs.log.cli", "run": "sitl.run.cli",
              "demo": "sitl.run.cli", "bench": "sitl.bench.cli",
              "scenarios": "sitl.scenarios.cli", "linkproxy": "sitl.link.cli",
              "sensors": "sitl.sensors.cli"}
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    assert set(commands) == set(owners)
    for name, module in owners.items():
        assert importlib.import_module(module) in SHELLS
        handler = commands[name].get_default("handler")
        assert handler.__module__ == module, name


if __name__ == "__main__":
    circles = module_circles()
    for circle in circles:
        print(" <-> ".join(circle))
    print(f"{len(circles)} module circle(s) in {', '.join(PACKAGES)}")
    sys.exit(1 if circles else 0)
