"""Regenerate the mission outputs quoted in README.md and docs/, and their figures, from real runs.

``make docs`` runs this. It flies the missions the pages quote, with the commands they quote,
in a scratch folder (so the outputs read ``runs/...`` as a user's do), and puts each output
between its page's markers::

    <!-- make docs: paper-run -->
    ... replaced ...
    <!-- /make docs -->

and each figure under docs/. Nothing else on the pages changes. A marker without an output of
that name, or an output without its marker, is an error: the pages and this list stay in step.
The benchmark tables are not made here: each keeps the command, date and machine it was
measured with (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))
BLOCK = re.compile(r"(<!-- make docs: (?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /make docs -->)",
                   re.S)


class DocsError(Exception):
    """A command the pages quote failed, or a page's markers and the outputs disagree."""


@dataclass(frozen=True)
class Output:
    """A command's output as a page quotes it: ``$ command`` first when ``show_command``."""

    command: tuple[str, ...]
    text: str
    show_command: bool = False

    def block(self) -> str:
        lines = ([f"$ {' '.join(self.command)}"] if self.show_command else []) + \
            self.text.rstrip("\n").splitlines()
        return "```\n" + "\n".join(lines) + "\n```\n"


def coopnav(cwd: Path, *args: str, ok_codes: tuple[int, ...] = (0,)) -> Output:
    """``coopnav ARGS`` run in ``cwd``: its output (stdout and stderr, as a terminal shows)."""
    done = subprocess.run([sys.executable, "-m", "sitl", *args], cwd=cwd, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=1800)
    if done.returncode not in ok_codes:
        raise DocsError(f"coopnav {' '.join(args)} exited {done.returncode}:\n{done.stdout}")
    return Output(("coopnav", *args), done.stdout)


def printed_path(out: Output, label: str) -> str:
    """The path after ``label:`` in ``out`` (``log:``, ``plot:``)."""
    found = re.search(rf"^{label}:\s+(\S+)$", out.text, re.M)
    if not found:
        raise DocsError(f"no '{label}:' line in the output of {' '.join(out.command)}")
    return found.group(1)


def goal_time(replay: Output, goal: int) -> str:
    """Goal ``goal``'s time (t) as replay prints it."""
    found = re.search(r"^goal times \(t\)\s+(.+) s$", replay.text, re.M)
    if not found:
        raise DocsError("replay printed no goal times")
    return found.group(1).split(", ")[goal - 1]


def make_outputs(work: Path, figures: Path) -> dict[str, Output]:
    """Fly the quoted missions in ``work``; their outputs by block name, their figures copied
    into ``figures``."""
    outputs: dict[str, Output] = {}
    run = coopnav(work, "run", "--scenario", "paper", "--planner", "adp", "--speedup", "10",
                  "--out", "runs")
    outputs["paper-run"] = run
    log = printed_path(run, "log")
    shutil.copy(work / printed_path(run, "plot"), figures / "paper-adp.png")
    # shown as a reader types it, for whatever run folder theirs is
    shown = "runs/paper-adp-*/run.mcap"
    replay = coopnav(work, "replay", log)
    outputs["paper-replay"] = Output(("coopnav", "replay", shown), replay.text,
                                     show_command=True)
    at = goal_time(replay, 2)
    goal2 = coopnav(work, "replay", log, "--plot", "g2.png", "--at", at)
    outputs["paper-replay-at-goal-2"] = Output(
        ("coopnav", "replay", shown, "--plot", "g2.png", "--at", at),
        goal2.text.splitlines()[-1], show_command=True)
    shutil.copy(work / "g2.png", figures / "paper-adp-goal-2.png")

    # the paper's Fig. 3: the potential-field rover stalls in the C-shape's cup (exit 1)
    stall = coopnav(work, "run", "--scenario", "paper", "--planner", "potential", "--speedup",
                    "max", "--out", "runs", ok_codes=(1,))
    shutil.copy(work / printed_path(stall, "plot"), figures / "paper-potential.png")

    targets = coopnav(work, "run", "--scenario", "targets", "--speedup", "max", "--out", "runs")
    outputs["targets-run"] = Output(targets.command, targets.text, show_command=True)
    shutil.copy(work / printed_path(targets, "plot"), figures / "targets-adp.png")
    outputs["targets-replay"] = Output(
        ("coopnav", "replay", "runs/targets-adp-*/run.mcap"),
        coopnav(work, "replay", printed_path(targets, "log")).text, show_command=True)

    demo = coopnav(work, "demo", "--speedup", "10", "--out", "runs")
    outputs["demo"] = Output(demo.command, demo.text, show_command=True)
    shutil.copy(work / printed_path(demo, "plot"), figures / "demo.png")
    return outputs


def fill(page: str, outputs: dict[str, Output], used: set[str]) -> str:
    """``page`` with each marked block replaced by its output (names added to ``used``)."""
    def replace(m: re.Match) -> str:
        name = m.group("name")
        if name not in outputs:
            raise DocsError(f"a block '{name}' that no command makes")
        used.add(name)
        return m.group(1) + outputs[name].block() + m.group(4)
    return BLOCK.sub(replace, page)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    try:
        with tempfile.TemporaryDirectory(prefix="coopnav-docs-") as tmp:
            outputs = make_outputs(Path(tmp), ROOT / "docs")
        used: set[str] = set()
        for page in PAGES:
            text = page.read_text()
            new = fill(text, outputs, used)
            if new != text:
                page.write_text(new)
                print(f"docs: {page.relative_to(ROOT)} regenerated")
        unused = sorted(set(outputs) - used)
        if unused:
            raise DocsError(f"outputs no page quotes: {', '.join(unused)}")
    except DocsError as exc:
        print(f"docs: {exc}", file=sys.stderr)
        return 1
    print("docs: figures in docs/ (paper-adp.png, paper-adp-goal-2.png, paper-potential.png, "
          "targets-adp.png, demo.png)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
