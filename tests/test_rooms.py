"""The rooms stay small enough to read: no module over 700 lines, no class over about 250, and
every package's shell defines its own subcommands, which the root in ``sitl.cli`` assembles.
(Which room may import which is import-linter's, run by ``make test`` before pytest.)"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("vehicles", "fusion", "gcs", "sitl")
MAX_MODULE_LINES = 700
MAX_CLASS_LINES = 260  # "about 250"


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
              "record": "gcs.log.cli", "replay": "gcs.log.cli", "run": "sitl.system.cli",
              "demo": "sitl.system.cli", "bench": "sitl.system.cli",
              "scenarios": "sitl.system.cli", "linkproxy": "sitl.system.cli",
              "sensors": "sitl.sensors.cli"}
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    assert set(commands) == set(owners)
    for name, module in owners.items():
        assert importlib.import_module(module) in SHELLS
        handler = commands[name].get_default("handler")
        assert handler.__module__ == module, name
