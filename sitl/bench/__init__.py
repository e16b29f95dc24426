"""The benchmarks (``coopnav bench``): SITL speedups and fusion accuracy
(:mod:`~sitl.bench.fusion_sitl`), the planners (:mod:`~sitl.bench.planners`), the team's targets
(:mod:`~sitl.bench.targets`), the multi-process system (:mod:`~sitl.bench.system`), faults
(:mod:`~sitl.bench.faults`) and the soak (:mod:`~sitl.bench.soak`)."""
