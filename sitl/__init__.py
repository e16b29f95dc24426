"""What exists only in simulation: world truth, simulated sensors, collision checks, the
ArduPilot-style autopilot emulator, the deterministic harness and the process launcher."""
