"""The lockstep clock of a run, both ends, and the wall clock: the wire protocol
(:mod:`~fusion.clock.protocol`), a participant's receiving side (:mod:`~fusion.clock.inbox`),
the participant (:mod:`~fusion.clock.participant`), the wall clock and the vehicles' own time
(:mod:`~fusion.clock.wall`), the master's pure barrier (:mod:`~fusion.clock.barrier`) and the
master (:mod:`~fusion.clock.master`), and what ``--clock`` asks (:mod:`~fusion.clock.options`).
It talks through :mod:`fusion.bus` and imports nothing of the fusion's filters."""
