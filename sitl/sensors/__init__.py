"""The simulated sensors of vehicles coopnav does not simulate (``coopnav sensors``): beside the
simulated vehicle, whose sensor models (:mod:`sitl.vehicle.sensing`) it reuses, and above it,
since it follows a vehicle through the ground station's MAVLink client."""
