"""The log: the MCAP layout, writer and reader (:mod:`~gcs.log.mcaplog`), the ``coopnav record``
recorder (:mod:`~gcs.log.record`), the Foxglove views (:mod:`~gcs.log.foxglove`), replay and the
run's measures (:mod:`~gcs.log.replay`) and the paper's figure (:mod:`~gcs.log.plots`)."""
