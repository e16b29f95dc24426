"""Ground control, in three rooms:

- :mod:`gcs.planner`: the planner of paper Section IV (C-obstacles, C-targets, roadmap,
  potentials, ADP). Pure: no MAVLink, zenoh, MCAP or plotting.
- :mod:`gcs.station`: the ground station (MAVLink clients as non-blocking exchanges, the mission
  manager, the ``coopnav gcs`` process).
- :mod:`gcs.log`: the log (MCAP layout, the ``coopnav record`` recorder, Foxglove views, replay,
  measures and plots).

The planner imports neither the station nor the log; both may import the planner.
"""
