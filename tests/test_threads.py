"""Thread discipline: the library's control loops run with every BLAS / OpenMP pool at one thread.

The controller below reads the pools' sizes from inside the loop (``threadpoolctl.threadpool_info``) while
the caller has set them to two threads: a loop that does not limit them sees two, and the test fails. After
the run the caller's setting is back.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from ffsr_pin.control.baselines import PDController
from ffsr_pin.scenario.presets import paper_two_link
from ffsr_pin.sim.batch import simulate_batch


class PoolSpy(PDController):
    """PD control that records the largest BLAS / OpenMP pool size at every period."""

    seen: list[int]

    def reset(self) -> None:
        super().reset()
        self.seen = []

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Any) -> np.ndarray:
        self.seen.append(max(pool["num_threads"] for pool in threadpool_info()))
        return super().compute(t, q, dq, ref)


def pool_sizes() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info()]


@pytest.mark.parametrize("batched", [False, True])
def test_the_loops_run_with_one_thread_per_pool_and_give_the_callers_back(batched: bool) -> None:
    scenario = replace(paper_two_link(), t_final=0.02)
    spy = PoolSpy(scenario.robot.n, Kp=20.0, Kd=15.0)
    with threadpool_limits(2):
        before = pool_sizes()
        assert max(before) == 2  # the caller's pools have two threads (numpy's OpenBLAS at least)
        if batched:
            law = spy.batched(2)
            simulate_batch([scenario.robot, scenario.robot], law, scenario.trajectory, t_final=scenario.t_final,
                           dt=scenario.dt)
            seen = law.seen
        else:
            scenario.run(spy)
            seen = spy.seen
        assert pool_sizes() == before
    assert len(seen) == 21 and set(seen) == {1}
