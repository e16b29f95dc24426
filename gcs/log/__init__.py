"""The log: the MCAP layout, writer and reader (:mod:`~gcs.log.mcaplog`), the ``coopnav record``
recorder (:mod:`~gcs.log.record`), the Foxglove views (:mod:`~gcs.log.foxglove`, their schemas in
:mod:`~gcs.log.foxglove_schemas`), the run's measures (:mod:`~gcs.log.measures`), the figure's
scene (:mod:`~gcs.log.scene`) and the paper's figure (:mod:`~gcs.log.plots`), and replay
(:mod:`~gcs.log.replay`)."""
