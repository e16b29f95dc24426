"""The system in the loop, in two rooms, and the ``coopnav`` command line's root
(:mod:`sitl.cli`):

- :mod:`sitl.vehicle`: the simulated vehicle: world truth, simulated sensors and collision
  checks, the ArduPilot-style autopilot emulator, and the ``coopnav sitl`` vehicle process.
- :mod:`sitl.system`: above it, the deterministic harness and mission simulation, the launcher
  and clock master of ``coopnav run``, scenario generation, the benchmarks and the demo.
"""
