"""The in-process simulation: the deterministic harness (:mod:`~sitl.sim.harness`) and the
mission simulation on it (:mod:`~sitl.sim.missionsim`), which step the same cores as the
multi-process run."""
