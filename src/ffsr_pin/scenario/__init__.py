"""Layer 7, scenarios: named, validated set-ups and the files that describe them.

``presets`` (:class:`~ffsr_pin.scenario.presets.Scenario`, the paper's Section 5,
arms on bases), ``perturbation`` (the uncertainty of a campaign) and ``files``
(TOML scenario files).
"""
