"""The acceptance criteria of the controller work on the paper's scenario (10 s, 1 kHz, true plant).

These are our own process's targets for the ``robust`` preset, not part of the
library: ``ffsr_pin.analysis.metrics.relative_figures`` computes the figures and
``ffsr_pin.analysis.metrics.within_limits`` compares them with these limits. Used by
``benchmarks/robust_sensitivity.py``, ``tests/test_adaptive_nn.py`` and
``tests/test_examples.py``.
"""

from __future__ import annotations

#: Limits on the figures of ``ffsr_pin.analysis.metrics.relative_figures`` (``pd_ratio`` is a lower bound).
PAPER_RUN_LIMITS = {
    "max_error": 5e-3,  # [rad] max |e_i| over TRACKING_WINDOW ([3, 10] s of the paper's run)
    "model_error": 0.2,  # relative RMS of f_hat vs f over LEARNING_WINDOW ([2, 10] s)
    "peak_after_1s": 1.25,  # x peak inverse-dynamics torque over PEAK_WINDOW (t >= 1 s)
    "peak_overall": 2.0,  # x peak inverse-dynamics torque, whole run
    "variation": 2.0,  # x total variation of the inverse-dynamics torque over TRACKING_WINDOW
    "lambda_change": 0.05,  # relative change of lambda_hat over LAMBDA_WINDOW ([5, 10] s)
    "pd_ratio": 10.0,  # PD RMS error / this RMS error over TRACKING_WINDOW, at least
}
