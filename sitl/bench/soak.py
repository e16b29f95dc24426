"""``coopnav bench soak``: the multi-process mission (``coopnav run``) flown again and again at
``--speedup max`` until a number of simulated hours have passed, watching for leaks.

After each mission this process (the one that runs the missions: the clock master, the
progress, a zenoh session per run) is measured: its resident memory (``VmRSS``), its open file
descriptors and its threads (Python's and the OS's); and, while each child of the mission
(recorder, fusion node, vehicles, ground station) is alive, its peak resident memory
(``VmHWM``) is read from ``/proc/<pid>/status`` by a sampling thread, as late in the mission as
the child lives. The verdict (:class:`SoakReport`) compares the last mission with the first:
resident memory (this process's, and each child's peak) grown by less than 10 %, and file
descriptors and threads grown by no more than :data:`COUNT_LEAK_LIMIT` (the least count of the
last :data:`TAIL_MISSIONS` missions against the first's: the runtime's worker threads come and
go between missions, a leak stays); and every mission succeeded.

The pure part (:class:`MissionSample`, :func:`soak_report`, the lines) needs no process; the
shell (:func:`soak`, :class:`ChildSampler`, :func:`own_usage`) reads ``/proc`` (Linux).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import os
import re
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from gcs.planner.kinds import PlannerKind
from sitl.run.mission import run
from sitl.run.options import RunOptions

log = logging.getLogger(__name__)

#: the largest relative growth of resident memory from the first mission to the last
RSS_GROWTH_LIMIT = 0.10
#: the largest growth of the open file descriptors, or of the threads, from the first mission
#: to the last that is not a leak
COUNT_LEAK_LIMIT = 2
#: the missions at the end whose least fd and thread counts are compared with the first's (a
#: leak grows with every mission; a worker thread of zenoh's runtime still ending does not)
TAIL_MISSIONS = 3
#: the children of a mission, in the order they are shown (others are shown after them)
CHILDREN = ("record", "fusion", "uav", "ugv", "gcs")
#: wall seconds between two readings of the children's /proc/<pid>/status
SAMPLE_PERIOD_WALL_S = 0.2
#: failed missions in a row after which the soak stops (a run that cannot start at all would
#: otherwise never add simulated time)
MAX_FAILURES_IN_ROW = 3
KIB_PER_MIB = 1024.0


# ---------------------------------------------------------------------------------------------
# the pure part

@dataclass(frozen=True)
class MissionSample:
    """One mission of the soak and what was measured after it."""

    #: 1 for the first mission
    index: int
    #: simulated seconds from the mission's start to its end (0 when it never started)
    mission_s: float
    #: wall seconds of the whole run, start-up and shut-down included
    wall_s: float
    success: bool
    #: the run's reason (its end of mission, or why it failed)
    reason: str
    #: the soak's own process after the mission (after a garbage collection): resident memory,
    #: open file descriptors, Python threads (threading.active_count) and OS threads
    rss_mib: float
    fds: int
    py_threads: int
    os_threads: int
    #: the peak resident memory (VmHWM) of each child of the mission, last read while it lived
    child_peak_rss_mib: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SoakReport:
    """The verdict of a soak: the last mission against the first."""

    missions: int
    #: simulated seconds of all the missions, and wall seconds of the whole soak
    sim_s: float
    wall_s: float
    #: the indices of the missions that failed
    failed: tuple[int, ...]
    #: the soak's own resident memory after the first mission and after the last, its growth
    #: ((last - first) / first), its largest after any mission, its least-squares trend, and
    #: its growth over the second half of the soak (from the middle mission to the last: a
    #: warm-up that levels off has none, a leak goes on)
    rss_first_mib: float
    rss_last_mib: float
    rss_growth: float
    rss_max_mib: float
    rss_trend_mib_per_mission: float
    rss_growth_second_half: float
    #: each child's peak resident memory in the first mission it was seen in and the last,
    #: and the growth of it
    child_first_mib: dict[str, float]
    child_last_mib: dict[str, float]
    child_growth: dict[str, float]
    #: open file descriptors and threads after the first mission, after the last, and the
    #: least of the last TAIL_MISSIONS missions (what is compared with the first)
    fds_first: int
    fds_last: int
    fds_tail_min: int
    py_threads_first: int
    py_threads_last: int
    py_threads_tail_min: int
    os_threads_first: int
    os_threads_last: int
    os_threads_tail_min: int
    fd_leak: bool
    thread_leak: bool
    #: why the soak is not ok (empty when it is)
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_json(self) -> dict[str, Any]:
        return _finite(dict(asdict(self), ok=self.ok))


def growth(first: float, last: float) -> float:
    """The relative growth from ``first`` to ``last`` (inf when it grew from nothing)."""
    if first > 0:
        return (last - first) / first
    return math.inf if last > first else 0.0


def trend(values: Sequence[float]) -> float:
    """The least-squares slope of ``values`` against their index (0 for fewer than two)."""
    n = len(values)
    if n < 2:
        return 0.0
    mean_x, mean_y = (n - 1) / 2.0, sum(values) / n
    num = sum((i - mean_x) * (v - mean_y) for i, v in enumerate(values))
    den = sum((i - mean_x) ** 2 for i in range(n))
    return num / den


def child_names(samples: Sequence[MissionSample]) -> list[str]:
    """The children seen in any sample, the usual ones first in :data:`CHILDREN`'s order."""
    seen = {n for s in samples for n in s.child_peak_rss_mib}
    return [n for n in CHILDREN if n in seen] + sorted(seen - set(CHILDREN))


def soak_report(samples: Sequence[MissionSample], wall_s: float = math.nan,
                rss_limit: float = RSS_GROWTH_LIMIT,
                count_limit: int = COUNT_LEAK_LIMIT, tail: int = TAIL_MISSIONS) -> SoakReport:
    """The verdict of the soak whose missions are ``samples`` (in order): not ok when a
    mission failed, when the soak's resident memory or a child's peak grew by ``rss_limit``
    or more from the first mission to the last, or when its file descriptors or threads (the
    least of the last ``tail`` missions after the first) grew by more than ``count_limit``."""
    problems: list[str] = []
    if not samples:
        nan = math.nan
        return SoakReport(0, 0.0, wall_s, (), nan, nan, nan, nan, 0.0, nan, {}, {}, {},
                          0, 0, 0, 0, 0, 0, 0, 0, 0, False, False, ("no mission flown",))
    first, last = samples[0], samples[-1]
    ends = samples[1:][-tail:] or [first]
    fds_end = min(s.fds for s in ends)
    py_end, os_end = min(s.py_threads for s in ends), min(s.os_threads for s in ends)
    failed = tuple(s.index for s in samples if not s.success)
    if failed:
        problems.append(f"{len(failed)} of {len(samples)} missions failed "
                        f"({', '.join(map(str, failed))})")
    rss_growth = growth(first.rss_mib, last.rss_mib)
    if not rss_growth < rss_limit:
        problems.append(f"the soak's resident memory grew {_pct(rss_growth)} "
                        f"({first.rss_mib:.1f} -> {last.rss_mib:.1f} MiB)")
    child_first, child_last, child_growth = {}, {}, {}
    for name in child_names(samples):
        values = [s.child_peak_rss_mib[name] for s in samples if name in s.child_peak_rss_mib]
        child_first[name], child_last[name] = values[0], values[-1]
        child_growth[name] = growth(values[0], values[-1])
        if not child_growth[name] < rss_limit:
            problems.append(f"the peak resident memory of {name} grew "
                            f"{_pct(child_growth[name])} ({values[0]:.1f} -> "
                            f"{values[-1]:.1f} MiB)")
    fd_leak = fds_end - first.fds > count_limit
    if fd_leak:
        problems.append(f"open file descriptors grew from {first.fds} to {fds_end} (the least "
                        f"of the last {len(ends)} missions)")
    thread_leak = (py_end - first.py_threads > count_limit or
                   os_end - first.os_threads > count_limit)
    if thread_leak:
        problems.append(f"threads grew from {first.py_threads} Python / {first.os_threads} OS "
                        f"to {py_end} / {os_end} (the least of the last {len(ends)} missions)")
    return SoakReport(
        missions=len(samples), sim_s=sum(s.mission_s for s in samples), wall_s=wall_s,
        failed=failed, rss_first_mib=first.rss_mib, rss_last_mib=last.rss_mib,
        rss_growth=rss_growth, rss_max_mib=max(s.rss_mib for s in samples),
        rss_trend_mib_per_mission=trend([s.rss_mib for s in samples]),
        rss_growth_second_half=growth(samples[len(samples) // 2].rss_mib, last.rss_mib),
        child_first_mib=child_first, child_last_mib=child_last, child_growth=child_growth,
        fds_first=first.fds, fds_last=last.fds, fds_tail_min=fds_end,
        py_threads_first=first.py_threads, py_threads_last=last.py_threads,
        py_threads_tail_min=py_end, os_threads_first=first.os_threads,
        os_threads_last=last.os_threads, os_threads_tail_min=os_end, fd_leak=fd_leak,
        thread_leak=thread_leak, problems=tuple(problems))


def _pct(value: float) -> str:
    return f"{value:+.1%}" if math.isfinite(value) else "from nothing"


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float as None (JSON has no inf or nan)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def sample_line(sample: MissionSample, first: MissionSample, sim_s: float,
                target_s: float) -> str:
    """The line shown after a mission: how it went, and the measures against the first."""
    verdict = "ok" if sample.success else f"FAILED ({sample.reason})"
    children = ", ".join(f"{n} {sample.child_peak_rss_mib[n]:.0f}"
                         for n in child_names([sample]))
    return (f"soak: mission {sample.index} {verdict}: {sample.mission_s:.1f} s simulated "
            f"({sim_s / 3600:.2f} of {target_s / 3600:g} h), {sample.wall_s:.1f} s wall; "
            f"RSS {sample.rss_mib:.1f} MiB ({_pct(growth(first.rss_mib, sample.rss_mib))}), "
            f"fds {sample.fds} ({sample.fds - first.fds:+d}), threads {sample.py_threads} "
            f"Python / {sample.os_threads} OS; children's peak RSS MiB: {children or '-'}")


def report_lines(samples: Sequence[MissionSample], report: SoakReport) -> list[str]:
    """The final table (a row per mission) and the verdict."""
    names = child_names(samples)
    head = "".join(f" {n[:7]:>7s}" for n in names)
    out = [f"soak: {report.missions} missions, {report.sim_s / 3600:.2f} simulated h in "
           f"{report.wall_s / 60:.1f} wall min",
           f"mission  ok   sim s  wall s  RSS MiB   fds  py thr  os thr |peak RSS MiB{head}"]
    for s in samples:
        peaks = "".join(f" {s.child_peak_rss_mib[n]:7.1f}" if n in s.child_peak_rss_mib
                        else f" {'-':>7s}" for n in names)
        out.append(f"{s.index:7d}  {'yes' if s.success else 'NO ':3s} {s.mission_s:7.1f} "
                   f"{s.wall_s:7.1f} {s.rss_mib:8.1f} {s.fds:5d} {s.py_threads:7d} "
                   f"{s.os_threads:7d} |{' ' * 12}{peaks}")
    out += [f"soak process RSS    {report.rss_first_mib:.1f} MiB after mission 1, "
            f"{report.rss_last_mib:.1f} MiB after mission {report.missions} "
            f"({_pct(report.rss_growth)})",
            f"{'':20s}max {report.rss_max_mib:.1f} MiB; trend "
            f"{report.rss_trend_mib_per_mission:+.3f} MiB per mission; "
            f"{_pct(report.rss_growth_second_half)} from mission "
            f"{report.missions // 2 + 1} to the last",
            _count_line("open fds", report.fds_first, report.fds_last, report.fds_tail_min,
                        report.fd_leak),
            _count_line("threads (Python)", report.py_threads_first, report.py_threads_last,
                        report.py_threads_tail_min, report.thread_leak),
            _count_line("threads (OS)", report.os_threads_first, report.os_threads_last,
                        report.os_threads_tail_min, report.thread_leak)]
    for n in names:
        g = report.child_growth[n]
        out.append(f"peak RSS {n:10s} {report.child_first_mib[n]:.1f} -> "
                   f"{report.child_last_mib[n]:.1f} MiB ({_pct(g)})"
                   f"{'  GREW' if not g < RSS_GROWTH_LIMIT else ''}")
    if report.ok:
        out.append(f"soak OK: resident memory grew less than {RSS_GROWTH_LIMIT:.0%}, no file "
                   f"descriptor or thread leak, every mission succeeded")
    else:
        out += ["soak NOT OK:"] + [f"  {p}" for p in report.problems]
    return out


def _count_line(what: str, first: int, last: int, tail_min: int, leak: bool) -> str:
    return (f"{what:19s} {first} after mission 1, {last} after the last (least of the last "
            f"{TAIL_MISSIONS}: {tail_min}){'  LEAK' if leak else ''}")


# ---------------------------------------------------------------------------------------------
# the shell: /proc and the missions

def proc_status(pid: int | str = "self") -> dict[str, str]:
    """The fields of ``/proc/<pid>/status`` (empty when the process is gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return {}
    fields = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        fields[key] = value.strip()
    return fields


def status_mib(fields: dict[str, str], key: str) -> float | None:
    """A ``kB`` field of a status (``VmRSS``, ``VmHWM``) in MiB, or None when absent."""
    value = fields.get(key, "")
    number = value.split()[0] if value else ""
    return int(number) / KIB_PER_MIB if number.isdigit() else None


@dataclass(frozen=True)
class OwnUsage:
    """This process's resident memory, open file descriptors and threads now."""

    rss_mib: float
    fds: int
    py_threads: int
    os_threads: int


def own_usage() -> OwnUsage:
    """This process's usage after a garbage collection (Linux /proc/self)."""
    gc.collect()
    fields = proc_status("self")
    return OwnUsage(status_mib(fields, "VmRSS") or math.nan, len(os.listdir("/proc/self/fd")),
                    threading.active_count(), int(fields.get("Threads", "0") or 0))


def read_processes(run_dir: Path) -> list[tuple[str, int]]:
    """The ``name pid`` lines of a run's ``processes.txt`` (none when not there yet)."""
    try:
        text = (run_dir / "processes.txt").read_text()
    except OSError:
        return []
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit():
            out.append((parts[0], int(parts[1])))
    return out


RUN_DIR_RE = re.compile(r"^run: .*, processes in (.+?), zenoh on ")


class ChildSampler:
    """The peak resident memory of each child of one run, read by a thread of its own.

    Given as the run's progress callback (:meth:`on_line`), it learns the run's folder from its
    first line and from then on reads the folder's ``processes.txt`` and each child's
    ``/proc/<pid>/status`` every ``period_s``, keeping the largest ``VmHWM`` of each name (a
    child started again is the same name). Only processes whose parent is this one are read,
    so a pid recycled after a child ended is never taken for it."""

    def __init__(self, period_s: float = SAMPLE_PERIOD_WALL_S) -> None:
        self.period_s = period_s
        self.run_dir: Path | None = None
        self._peaks: dict[str, float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._me = str(os.getpid())

    def on_line(self, line: str) -> None:
        """A progress line of the run: the first names its folder (the others are logged)."""
        log.debug("%s", line)
        if self.run_dir is None:
            found = RUN_DIR_RE.match(line)
            if found:
                self.run_dir = Path(found.group(1))
                self.sample()
                self._thread = threading.Thread(target=self._loop, name="soak-sampler",
                                                daemon=True)
                self._thread.start()

    def sample(self) -> None:
        """Read each live child's peak resident memory once."""
        if self.run_dir is None:
            return
        for name, pid in read_processes(self.run_dir):
            fields = proc_status(pid)
            peak = status_mib(fields, "VmHWM")
            if peak is None or fields.get("PPid") != self._me:
                continue  # gone, a zombie, or not ours
            with self._lock:
                self._peaks[name] = max(self._peaks.get(name, 0.0), peak)

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def stop(self) -> dict[str, float]:
        """Stop the thread; the peaks read (MiB by child name)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        with self._lock:
            return dict(self._peaks)


@dataclass(frozen=True)
class Flown:
    """How one mission of the soak went (from its summary, or the error that ended it)."""

    success: bool
    reason: str
    mission_s: float
    interrupted: bool = False


def fly_one(scenario: str, out: Path, sampler: ChildSampler) -> Flown:
    """One mission at ``--speedup max`` with the ADP planner, ``sampler`` on its progress."""
    try:
        summary = run(RunOptions(scenario=scenario, planner=PlannerKind.ADP, speedup=math.inf,
                                 out=out, progress=sampler.on_line, analyse_apart=True))
    except Exception as exc:  # noqa: BLE001 - a soak reports a failed mission and goes on
        log.exception("the mission could not be flown")
        return Flown(False, f"{type(exc).__name__}: {exc}", 0.0)
    return Flown(summary.success, summary.reason, summary.mission_s, summary.interrupted)


def soak(sim_hours: float = 2.0, scenario: str = "paper", out: Path = Path("runs/soak"),
         json_path: Path | None = None,
         progress: Callable[[str], None] | None = print) -> SoakReport:
    """Fly the mission of ``scenario`` again and again until ``sim_hours`` simulated hours
    have passed (summed over the missions), measuring after each; shows a line per mission,
    then the table and the verdict (``progress``; None: quiet), and writes ``{"missions":
    [...], "report": {...}}`` to ``json_path`` when given. A failed mission is reported and
    the soak goes on (it stops after :data:`MAX_FAILURES_IN_ROW` in a row, or at Ctrl-C)."""
    say = progress or (lambda line: None)
    target_s = sim_hours * 3600.0
    say(f"soak: {scenario}, planner adp, speedup max, until {sim_hours:g} simulated h; "
        f"runs in {out}")
    samples: list[MissionSample] = []
    sim_s, in_row = 0.0, 0
    wall0 = time.monotonic()
    while sim_s < target_s:
        sampler = ChildSampler()
        start = time.monotonic()
        try:
            flown = fly_one(scenario, out, sampler)
        finally:
            peaks = sampler.stop()
        wall_s = time.monotonic() - start
        usage = own_usage()
        sample = MissionSample(len(samples) + 1, flown.mission_s, wall_s, flown.success,
                               flown.reason, usage.rss_mib, usage.fds, usage.py_threads,
                               usage.os_threads, peaks)
        samples.append(sample)
        sim_s += flown.mission_s
        say(sample_line(sample, samples[0], sim_s, target_s))
        if flown.interrupted:
            say("soak: interrupted; the missions so far follow")
            break
        in_row = 0 if flown.success else in_row + 1
        if in_row >= MAX_FAILURES_IN_ROW:
            say(f"soak: {in_row} missions failed in a row; stopping")
            break
    report = soak_report(samples, time.monotonic() - wall0)
    for line in report_lines(samples, report):
        say(line)
    if json_path is not None:
        write_json(json_path, samples, report)
    return report


def write_json(path: Path, samples: Sequence[MissionSample], report: SoakReport) -> None:
    """``{"missions": [...], "report": {...}}`` to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"missions": [_finite(asdict(s)) for s in samples], "report": report.to_json()}
    path.write_text(json.dumps(doc, indent=2) + "\n")


# ---------------------------------------------------------------------------------------------
# the command line (``coopnav bench soak``)

def run_command(args: argparse.Namespace) -> int:
    """``coopnav bench soak`` (its options in :mod:`sitl.bench.cli`): 0 when the soak is ok,
    1 otherwise."""
    report = soak(args.sim_hours, args.scenario, args.out, args.json,
                  progress=lambda line: print(line, flush=True))
    return 0 if report.ok else 1
