"""One mission with every part as its own process (``coopnav run``, ``coopnav demo``): the entry
(:mod:`~sitl.run.main`), the mission with coopnav's vehicles (:mod:`~sitl.run.mission`) or
ArduPilot's (:mod:`~sitl.run.ardupilot_mission`, :mod:`~sitl.run.ardupilot`), its children
(:mod:`~sitl.run.children`), what it hears on the bus (:mod:`~sitl.run.follower`), its summary
(:mod:`~sitl.run.summary`) and options (:mod:`~sitl.run.options`), the launcher
(:mod:`~sitl.run.launcher`), ``--secure`` (:mod:`~sitl.run.runsecrets`) and the demo
(:mod:`~sitl.run.demo`)."""
