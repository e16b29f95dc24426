"""The system level: the deterministic harness (:mod:`~sitl.system.harness`) and mission
simulation (:mod:`~sitl.system.missionsim`), the launcher (:mod:`~sitl.system.launcher`), clock
master (:mod:`~sitl.system.clockmaster`) and ``coopnav run`` (:mod:`~sitl.system.run`), scenario
generation (:mod:`~sitl.system.scenariogen`), the benchmarks and the demo."""
