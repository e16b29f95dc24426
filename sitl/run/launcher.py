"""Starting and stopping coopnav processes: free loopback ports, one common epoch, every child
ended by its own pid (SIGTERM, then SIGKILL), even when the caller fails.

Each child runs in a session of its own, so a Ctrl-C at the terminal reaches only the process
that started it, which then stops its children in its own order (the recorder last); and each
is sent SIGTERM by the kernel should that process die without stopping it (Linux)."""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from vehicles.scenario import VehicleKind

log = logging.getLogger(__name__)


def _die_with_parent() -> None:
    """In the child, before it runs: SIGTERM when its parent dies (prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the caller's own stop has to do


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that is free now (UDP by default)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def coopnav_argv(*args: str) -> list[str]:
    """The command line that runs ``coopnav ARGS`` with this interpreter."""
    return [sys.executable, "-m", "sitl", *args]


def sitl_argv(kind: VehicleKind, scenario: str, sysid: int, mavlink: str,
              speedup: float | None = None, epoch_wall_s: float | None = None,
              gcs_timeout_s: float | None = None, extra: tuple[str, ...] = ()) -> list[str]:
    """``coopnav sitl`` of a vehicle (``speedup`` and ``epoch_wall_s`` for the wall clock)."""
    argv = ["sitl", kind.value, "--scenario", scenario, "--sysid", str(sysid),
            "--mavlink", mavlink]
    if speedup is not None:
        argv += ["--speedup", f"{speedup:g}"]
    if epoch_wall_s is not None:
        argv += ["--epoch", repr(epoch_wall_s)]
    if gcs_timeout_s is not None:
        argv += ["--gcs-timeout", f"{gcs_timeout_s:g}"]
    return coopnav_argv(*argv, *extra)


@dataclass
class ManagedProcess:
    name: str
    popen: subprocess.Popen
    log_path: Path | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def cpu_seconds(self) -> float:
        """User + system CPU time of the process so far (Linux /proc)."""
        try:
            fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return float("nan")
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def terminate(self) -> None:
        """SIGTERM, and SIGCONT after it: a stopped process (SIGSTOP, a debugger's) handles
        the SIGTERM once continued, as a shell's ``kill`` of a stopped job has it."""
        if self.popen.poll() is None:
            try:
                os.kill(self.pid, signal.SIGTERM)
                os.kill(self.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM (:meth:`terminate`), then SIGKILL after ``timeout_s``; returns the exit
        status."""
        return stop_together([self], timeout_s)[0]


@dataclass
class ProcessGroup:
    """Children started together and stopped together (a context manager)."""

    log_dir: Path | None = None
    processes: list[ManagedProcess] = field(default_factory=list)

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              interactive: bool = False, cwd: Path | None = None) -> ManagedProcess:
        """Start a child; its output goes to ``log_dir/NAME.log`` (``NAME-2.log`` and on for
        a name started again; or, ``interactive``, to pipes the caller reads and writes as
        text)."""
        path = None
        session = {"start_new_session": True, "preexec_fn": _die_with_parent, "cwd": cwd}
        if interactive:
            popen = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, env=env, text=True, bufsize=1,
                                     **session)
        else:
            out = subprocess.DEVNULL
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                path = self.log_dir / f"{name}.log"
                n = 1
                while path.exists():  # a child started again keeps the first one's log
                    n += 1
                    path = self.log_dir / f"{name}-{n}.log"
                out = path.open("wb")
            popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out,
                                     stderr=subprocess.STDOUT, env=env, **session)
            if out is not subprocess.DEVNULL:
                out.close()
        proc = ManagedProcess(name, popen, path)
        self.processes.append(proc)
        log.debug("started %s (pid %d): %s", name, popen.pid, " ".join(argv))
        return proc

    def crashed(self) -> list[ManagedProcess]:
        return [p for p in self.processes if not p.alive()]

    def stop_all(self, timeout_s: float = 5.0) -> None:
        stop_together(list(reversed(self.processes)), timeout_s)

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


def stop_together(procs: list[ManagedProcess], timeout_s: float = 5.0) -> list[int | None]:
    """SIGTERM to each of ``procs`` at once (:meth:`ManagedProcess.terminate`), then wait for
    them all; SIGKILL to those still there after ``timeout_s``. Their exit statuses, in order:
    they shut down side by side, not one after another."""
    for proc in procs:
        proc.terminate()
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.popen.wait(max(deadline - time.monotonic(), 0.0))
        except subprocess.TimeoutExpired:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.popen.wait(timeout_s)
    return [proc.popen.returncode for proc in procs]


def wait_for(condition, timeout_s: float, period_s: float = 0.05) -> bool:
    """Poll ``condition()`` until true or ``timeout_s`` wall seconds pass."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return bool(condition())
