"""The planner of paper Section IV: C-obstacles and C-targets (:mod:`~gcs.planner.cspace`), the
roadmap (:mod:`~gcs.planner.roadmap`), the potentials (13)-(14) (:mod:`~gcs.planner.potential`),
Q-learning (15)-(16) (:mod:`~gcs.planner.adp`) and the planners behind one protocol
(:mod:`~gcs.planner.planners`). Pure: ``plan(map, ...) -> plan``; no MAVLink, zenoh, MCAP or
plotting, and nothing of the ground station or the log."""
