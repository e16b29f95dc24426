"""The system in the loop, in rooms, and the ``coopnav`` command line's root (:mod:`sitl.cli`):

- :mod:`sitl.vehicle`: the simulated vehicle: world truth, simulated sensors and collision
  checks, the ArduPilot-style autopilot emulator, and the ``coopnav sitl`` vehicle process.
- :mod:`sitl.sensors`: simulated sensors for a vehicle coopnav does not simulate.
- :mod:`sitl.link`: a MAVLink link with faults (``coopnav linkproxy``).
- :mod:`sitl.scenarios`: the shipped scenarios and the scenario generator.
- :mod:`sitl.sim`: the deterministic in-process harness and mission simulation.
- :mod:`sitl.run`: one mission with every part a process (``coopnav run``), the launcher, the
  demo.
- :mod:`sitl.bench`: the benchmarks and the soak.
"""
