"""Target tracking: the constant-velocity Kalman tracker of the targets' looks
(:mod:`~fusion.tracking.tracker`); its tracks go out as :class:`fusion.bus.tracks.Track`."""
