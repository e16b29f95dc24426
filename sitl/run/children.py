"""The child processes of a run (:class:`RunChildren`: their group, CPU seconds, stop order) and
the command line of a lockstep link proxy in front of a vehicle."""

from __future__ import annotations

import math
import socket

from fusion.clock.protocol import mavlink_stream

from sitl.run.launcher import ProcessGroup, coopnav_argv, stop_together
from sitl.link.faults import LinkFaults

class RunChildren:
    """The children of a run (``procs``) and their CPU seconds (``cpu_s``)."""

    procs: ProcessGroup
    cpu_s: dict[str, float]

    def child(self, name: str):
        """The latest process of the child ``name`` (a restarted one's new process)."""
        return next(p for p in reversed(self.procs.processes) if p.name == name)

    def sample_cpu(self) -> None:
        """Each live child's CPU seconds so far into ``cpu_s`` (a child that has ended keeps
        its last sample)."""
        for proc in self.procs.processes:
            if proc.alive():
                cpu = proc.cpu_seconds()
                if math.isfinite(cpu):
                    self.cpu_s[proc.name] = cpu

    def stop(self) -> None:
        """Everyone but the recorder first (so it records their last words), then the
        recorder, which closes the log."""
        self.sample_cpu()
        stop_together([p for p in reversed(self.procs.processes) if p.name != "record"])
        if any(p.name == "record" for p in self.procs.processes):
            self.child("record").stop(timeout_s=15.0)


def link_name(vehicle: str) -> str:
    """The participant name of the link proxy in front of ``vehicle``."""
    return f"link-{vehicle}"


def linkproxy_argv(vehicle: str, listen: str, to: str, faults: LinkFaults, seed: int,
                   extra: tuple[str, ...]) -> list[str]:
    """``coopnav linkproxy`` on the lockstep clock between ``vehicle`` (on the ``listen`` side)
    and the ground station (``to``)."""
    return coopnav_argv(
        "linkproxy", "--listen", listen, "--to", to, "--loss", f"{faults.loss:g}",
        "--dup", f"{faults.dup:g}", "--reorder", f"{faults.reorder:g}",
        "--delay", f"{faults.delay_s * 1000:g}", "--corrupt", f"{faults.corrupt:g}",
        "--seed", str(seed), "--name", link_name(vehicle), "--streams",
        f"{mavlink_stream(vehicle, 'up')},{mavlink_stream(vehicle, 'down')}", *extra)


def tcp_port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0
