"""The bus: what every coopnav process needs to talk on zenoh, and nothing of the fusion's
filters. The session (:mod:`~fusion.bus.session`), its configuration and credentials
(:mod:`~fusion.bus.config`), the shared ``--zenoh-*`` options (:mod:`~fusion.bus.options`),
the keys and JSON Schemas of the messages (:mod:`~fusion.bus.schemas`), their codecs to and from
the typed records (:mod:`~fusion.bus.codecs`), the target track record
(:mod:`~fusion.bus.tracks`) and a restarted participant's catch-up from the recorder
(:mod:`~fusion.bus.history`)."""
