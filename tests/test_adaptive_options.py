"""The adaptive law is built from an options object checked against its declaration (issue 21, item 3).

References: the declaration :data:`ADAPTIVE_NN_PARAMETERS` itself (names, order, defaults), and the controller's
behaviour given the same values again (a preset's options passed back as keywords). The fields of the options object
against the declaration: ``tests/test_controller_parameters.py::test_adaptive_declaration_is_the_constructors_options``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ffsr_pin import scenarios
from ffsr_pin.control.adaptive_law import (
    ADAPTIVE_NN_PARAMETERS,
    AdaptiveNNRobustController,
    adaptive_nn_options,
)
from ffsr_pin.control.parameters import REQUIRED, ParameterError

GAINS = {"Lambda": 6.0, "Kp": 20.0, "Kd": 15.0, "epsilon_M": 0.9, "eta": 20.0, "gamma1": 8.0, "gamma2": 0.1}


def test_defaults_are_the_declared_ones_and_the_options_are_frozen() -> None:
    law = AdaptiveNNRobustController(2, dt=1e-3, **GAINS)
    for p in ADAPTIVE_NN_PARAMETERS:
        given = GAINS[p.name] if p.default is REQUIRED else p.default
        np.testing.assert_equal(getattr(law.options, p.name), p.check(given, 2))
    assert law.options.nodes == 64 and law.network.nodes == 64 and law.nn_input == "shared"
    with pytest.raises(dataclasses.FrozenInstanceError):
        law.options.nodes = 3


def test_unknown_missing_and_bad_parameters_are_named() -> None:
    with pytest.raises(ParameterError, match="lamda0.*lambda0"):  # a close match is suggested
        AdaptiveNNRobustController(2, dt=1e-3, **GAINS, lamda0=1.0)
    without_eta = {k: v for k, v in GAINS.items() if k not in ("eta", "Kd")}
    with pytest.raises(ParameterError, match="Kd, eta: must be given"):
        AdaptiveNNRobustController(2, dt=1e-3, **without_eta)
    with pytest.raises(ParameterError, match="nodes"):
        AdaptiveNNRobustController(2, dt=1e-3, **GAINS, nodes=0)
    with pytest.raises(ParameterError, match="Lambda"):
        adaptive_nn_options(2, {**GAINS, "Lambda": np.ones(3)})  # (n,) checked against n


def test_a_preset_and_its_options_given_again_build_the_same_law() -> None:
    """The preset factory passes the declared parameters as keywords; the same values passed again through the
    options object give a law that computes the same torques and weights."""
    sc = scenarios.paper_two_link()
    preset = sc.controller("robust")
    again = AdaptiveNNRobustController(2, dt=sc.dt, name="again", **vars(preset.options))
    ref = sc.trajectory.sample(0.3)
    q, dq = ref.q - np.array([0.02, -0.01]), ref.dq + np.array([0.05, 0.1])
    for k in range(5):
        np.testing.assert_array_equal(preset.compute(0.3 + k * sc.dt, q, dq, ref),
                                      again.compute(0.3 + k * sc.dt, q, dq, ref))
    np.testing.assert_array_equal(preset.theta, again.theta)
    assert again.name == "again" and preset.name == "robust"
