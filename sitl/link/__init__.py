"""A MAVLink link with faults: the faults' pure core (:mod:`~sitl.link.faults`), the datagram
proxy (:mod:`~sitl.link.proxy`) and ``coopnav linkproxy`` (:mod:`~sitl.link.cli`)."""
