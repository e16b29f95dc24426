"""Scenario files shipped with coopnav (``--scenario NAME`` names one of them), the scenario
generator (:mod:`~sitl.scenarios.generator`) and ``coopnav scenarios`` (:mod:`~sitl.scenarios.cli`)."""
