"""Fusion and the bus every process talks on, in rooms:

- :mod:`fusion.bus`: the zenoh session, its configuration and options, the messages' keys,
  schemas and codecs, the target track record and a restarted participant's history. No filters.
- :mod:`fusion.clock`: the lockstep clock, both ends (participant and master), and the wall clock.
  No filters.
- :mod:`fusion.mapping`: the obstacle map fused with filterpy, its grouping, features, cells,
  compiled kernels, settings and policy.
- :mod:`fusion.tracking`: the target tracker (Kalman filters, gating, assignment).
- on top, the ``coopnav fusion`` process: :mod:`fusion.fuser` (scans in, map and tracks out),
  :mod:`fusion.node` (on the bus and the clock) and :mod:`fusion.cli`.

The ground station, the log and the simulated vehicles use only the bus and the clock.
"""
