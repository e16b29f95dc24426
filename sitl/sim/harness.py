"""The deterministic harness: every vehicle of a scenario stepped in one process on a fixed clock.

No sockets and no wall clock. Each vehicle is the same :class:`~sitl.vehicle.simvehicle.SimVehicle` the
``coopnav sitl`` process runs; its MAVLink traffic is packed to bytes and parsed back through the
real codec on an in-memory link, and :meth:`Harness.link` gives a ground-station link with the
same interface as a socket one, whose ``recv`` advances the simulation while it waits (for
scripts and tests that wait), and whose :meth:`HarnessLink.take` hands over what the vehicle
sent (for a ground station that never waits, stepped a quantum at a time as in ``coopnav
run``). As the ground station's UDP socket of a run (``udpin``), the link learns where the
vehicle is from its first message: nothing sent before that reaches the vehicle. A given
scenario, seed and sequence of commands always produce the same run.
"""

from __future__ import annotations

from collections import deque
from typing import Mapping

from vehicles.mavlink import (AUTOPILOT_COMPONENT, GCS_COMPONENT, GCS_SYSID, Codec,
                              MAVLinkMessage)
from vehicles.scenario import Scenario
from sitl.vehicle.autopilot import AutopilotConfig
from sitl.vehicle.simvehicle import DEFAULT_DT_S, SimVehicle, detect_rng, vehicle_rng
from sitl.vehicle.targets import TargetTruth


def default_sysids(scenario: Scenario) -> dict[str, int]:
    """System ids in scenario order: the first vehicle is 1, the next 2, ..."""
    return {name: i + 1 for i, name in enumerate(scenario.vehicles)}


class HarnessLink:
    """The ground station's end of one vehicle's in-memory MAVLink link."""

    def __init__(self, harness: "Harness", name: str, sysid: int) -> None:
        self.harness = harness
        self.name = name
        self.gcs_codec = Codec(GCS_SYSID, GCS_COMPONENT)
        self.vehicle_codec = Codec(sysid, AUTOPILOT_COMPONENT)
        self.to_vehicle: deque[bytes] = deque()
        self.to_gcs: deque[MAVLinkMessage] = deque()
        #: whether the ground station's end has heard from the vehicle (and so can answer)
        self.peer_known = False

    def now(self) -> float:
        return self.harness.t_s

    def send(self, msg: MAVLinkMessage) -> bool:
        """Queue ``msg`` for the vehicle; False before the link has heard from it."""
        if self.peer_known:
            self.to_vehicle.append(self.gcs_codec.encode(msg))
        return self.peer_known

    def send_raw(self, data: bytes) -> None:
        """Inject raw bytes (corrupt datagrams in tests)."""
        self.to_vehicle.append(bytes(data))

    def recv(self, timeout_s: float) -> MAVLinkMessage | None:
        """The next message from the vehicle, stepping the simulation up to ``timeout_s``."""
        harness, to_gcs = self.harness, self.to_gcs
        deadline = harness.t_s + timeout_s
        while not to_gcs and harness.t_s + 1e-9 < deadline:
            harness.step()
        if not to_gcs:
            return None
        self.peer_known = True
        return to_gcs.popleft()

    def take(self) -> list[MAVLinkMessage]:
        """Everything the vehicle has sent and the ground station not yet taken, in order."""
        out = list(self.to_gcs)
        self.to_gcs.clear()
        self.peer_known |= bool(out)
        return out

    def _deliver(self, vehicle: SimVehicle) -> list[MAVLinkMessage]:
        if not self.to_vehicle:  # the usual step: nothing sent, and so no new bad input either
            return []
        out: list[MAVLinkMessage] = []
        while self.to_vehicle:
            for msg in self.vehicle_codec.decode(self.to_vehicle.popleft()):
                out += vehicle.receive(msg)
        vehicle.autopilot.bad_input_count = self.vehicle_codec.bad_data
        return out

    def _emit(self, msgs: list[MAVLinkMessage]) -> None:
        for msg in msgs:
            self.to_gcs.extend(self.gcs_codec.decode(self.vehicle_codec.encode(msg)))


class Harness:
    """All vehicles of ``scenario`` on one fixed clock of ``dt_s`` simulated seconds."""

    def __init__(self, scenario: Scenario, seed: int | None = None,
                 configs: Mapping[str, AutopilotConfig] | None = None,
                 dt_s: float = DEFAULT_DT_S) -> None:
        self.scenario = scenario
        self.dt_s = dt_s
        self.steps = 0
        self.t_s = 0.0  # steps * dt_s, kept with steps: read on every poll of every link
        sysids = default_sysids(scenario)
        seed = scenario.mission.seed if seed is None else seed
        self.vehicles: dict[str, SimVehicle] = {}
        self.links: dict[str, HarnessLink] = {}
        targets = TargetTruth.of(scenario, seed)  # one truth, read by every vehicle
        #: the targets' true motion (None: the scenario has none)
        self.target_truth = targets
        for name, spec in scenario.vehicles.items():
            config = (configs or {}).get(name) or AutopilotConfig(sysid=sysids[name])
            self.vehicles[name] = SimVehicle(spec, scenario, config,
                                             vehicle_rng(seed, config.sysid), dt_s,
                                             targets=targets,
                                             detect_rng=detect_rng(seed, config.sysid))
            self.links[name] = HarnessLink(self, name, config.sysid)

    def link(self, name: str) -> HarnessLink:
        return self.links[name]

    def step(self) -> None:
        """One fixed step of every vehicle: deliver what was sent, then advance the physics."""
        for vehicle, link in zip(self.vehicles.values(), self.links.values()):  # same order
            out = link._deliver(vehicle)
            out += vehicle.step()
            link._emit(out)
        self.steps += 1
        self.t_s = self.steps * self.dt_s

    def run_for(self, duration_s: float) -> None:
        self.run_to(self.t_s + duration_s)

    def run_to(self, t_s: float) -> None:
        """Step until the clock reaches ``t_s`` (as :meth:`SimVehicle.advance_to`)."""
        while self.t_s + self.dt_s <= t_s + 1e-9:
            self.step()
