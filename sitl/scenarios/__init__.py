"""Scenario files shipped with coopnav; ``--scenario NAME`` names one of them."""
