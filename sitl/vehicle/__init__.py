"""The simulated vehicle: world truth, sensors and collisions (:mod:`~sitl.vehicle.simvehicle`),
the ArduPilot-style autopilot emulator (:mod:`~sitl.vehicle.autopilot` and its parts), the
mission and parameter protocols, and the ``coopnav sitl`` process
(:mod:`~sitl.vehicle.process`)."""
