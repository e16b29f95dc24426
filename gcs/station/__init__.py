"""The ground station: the MAVLink link (:mod:`~gcs.station.link`), requests to a vehicle as
non-blocking exchanges (:mod:`~gcs.station.exchanges`) against the client's narrow port
(:mod:`~gcs.station.clientport`), the per-vehicle client (:mod:`~gcs.station.mavclient`), the
mission manager (:mod:`~gcs.station.manager`) whose parts report through the mission's records
(:mod:`~gcs.station.missionrecords`), the station's pure core (:mod:`~gcs.station.core`), the bus
records it publishes (:mod:`~gcs.station.messages`) and the ``coopnav gcs`` process
(:mod:`~gcs.station.node`)."""
