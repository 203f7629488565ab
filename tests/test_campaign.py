"""Monte-Carlo campaigns: seeded perturbations that stay physical; reproducible, fault-tolerant Dask runs.

Tiny campaigns of the paper's two-link scenario cut to a fraction of a second.
The Dask tests start real worker processes on 127.0.0.1. Executions are counted
independently of the campaign code: the scenario's disturbance appends one line
to a file at ``t = 0`` of every run it drives (a worker process imports this
module to unpickle it).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ffsr_pin.disturbances import Disturbance, PaperDisturbance
from ffsr_pin.scenario.presets import Scenario, paper_two_link
from ffsr_pin.trajectories import Reference
from ffsr_pin.validation import check_model_inertias

distributed = pytest.importorskip("distributed")
pa = pytest.importorskip("pyarrow")

from ffsr_pin import campaign, cli  # noqa: E402
from ffsr_pin.campaign import batches  # noqa: E402
from ffsr_pin.control import PDController  # noqa: E402
from ffsr_pin.control.registry import build_controller  # noqa: E402
from ffsr_pin.exceptions import ConfigurationError  # noqa: E402
from ffsr_pin.scenario.perturbation import (  # noqa: E402
    PerturbedController,
    Uncertainty,
    draw_sample,
    perturbed_robot,
    perturbed_scenario,
    scaled_inertia,
)

CONTROLLERS = ["pd", "computed_torque"]


class CountingDisturbance(Disturbance):
    """The paper's disturbance, logging ``pid`` to ``path`` once per run (at ``t == 0``)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.inner = PaperDisturbance(0.1)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        if t == 0.0:
            with open(self.path, "a") as handle:  # one short O_APPEND write: atomic across processes
                handle.write(f"{os.getpid()}\n")
        return self.inner(t, q, dq)


def executions(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def settled(path: Path, quiet: float = 2.0, timeout: float = 60.0) -> int:
    """The execution count once it has not changed for ``quiet`` seconds."""
    deadline = time.monotonic() + timeout
    count, since = executions(path), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.1)
        now = executions(path)
        if now != count:
            count, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            break
    return count


@pytest.fixture(scope="module")
def base_scenario() -> Scenario:
    return paper_two_link()


def short(scenario: Scenario, t_final: float = 0.3, **changes: Any) -> Scenario:
    return dataclasses.replace(scenario, t_final=t_final, **changes)


def pairs(table: Any) -> list[tuple[int, str]]:
    return list(zip(table.column("sample").to_pylist(), table.column("controller").to_pylist(), strict=True))


@pytest.fixture(scope="module")
def cluster() -> Any:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0",
                      worker_dashboard_address="127.0.0.1:0", silence_logs=40) as local:
        yield local


# ---------------------------------------------------------------------------------------------- perturbation
def test_sample_depends_only_on_seed_and_index(base_scenario: Scenario) -> None:
    u = Uncertainty()
    forward = [draw_sample(base_scenario.robot, u, 7, i).parameters() for i in range(6)]
    backward = [draw_sample(base_scenario.robot, u, 7, i).parameters() for i in reversed(range(6))][::-1]
    assert forward == backward
    assert forward[0] != forward[1]
    assert draw_sample(base_scenario.robot, u, 8, 0).parameters() != forward[0]


@pytest.mark.parametrize("spread", [0.3, 0.95])
def test_every_sampled_plant_is_physical(base_scenario: Scenario, spread: float) -> None:
    robot = base_scenario.robot
    nominal_inertias = [pin.Inertia(i) for i in base_scenario.nominal.model.inertias]
    u = Uncertainty(link_mass=spread, link_inertia=spread, link_com=spread, base_mass=spread, base_inertia=spread)
    for i in range(100):
        sample = draw_sample(robot, u, 3, i)
        plant = perturbed_robot(robot, sample)
        check_model_inertias(plant.model)  # independent of the SpaceRobot constructor's own check
        for k in range(robot.model.njoints - 2):
            old, new = robot.model.inertias[k + 2], plant.model.inertias[k + 2]
            assert new.mass == pytest.approx(old.mass * sample.link_mass_scale[k], rel=1e-14)
            np.testing.assert_allclose(new.lever, old.lever + sample.link_com_shift[k], atol=1e-15)
            assert np.all(np.abs(sample.link_com_shift[k]) <= spread * np.linalg.norm(old.lever) + 1e-15)
            assert abs(sample.link_mass_scale[k] - 1.0) <= spread
        assert plant.model.inertias[1].mass == pytest.approx(robot.model.inertias[1].mass * sample.base_mass_scale)
    # the controller's nominal model is never touched
    for before, after in zip(nominal_inertias, base_scenario.nominal.model.inertias, strict=True):
        assert before.isApprox(after, 0.0)


def box_inertia(mass: float, sides: np.ndarray) -> np.ndarray:
    a, b, c = sides
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def test_scaled_inertia_matches_a_resized_box() -> None:
    # Scaling the second moment s_i = m a_i^2 / 12 of a box by k is the box with side a_i sqrt(k).
    mass, sides = 3.0, np.array([0.2, 0.5, 1.3])
    rotation = pin.rpy.rpyToMatrix(0.3, -0.2, 0.7)
    body = pin.Inertia(mass, np.array([0.1, 0.0, 0.0]), rotation @ box_inertia(mass, sides) @ rotation.T)
    order = np.argsort(np.diag(box_inertia(mass, sides)))  # the principal axes in ascending moments
    factors = np.array([1.3, 0.8, 1.1])  # along the ascending-moment axes
    side_factor = np.empty(3)
    side_factor[order] = factors
    expected = rotation @ box_inertia(mass * 1.2, sides * np.sqrt(side_factor)) @ rotation.T
    scaled = scaled_inertia(body, 1.2, factors, np.array([0.0, 0.05, 0.0]))
    np.testing.assert_allclose(scaled.inertia, expected, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(scaled.lever, [0.1, 0.05, 0.0])
    assert scaled_inertia(body, 1.0, np.ones(3), np.zeros(3)) is body


def test_uncertainty_refuses_bad_spreads() -> None:
    with pytest.raises(ConfigurationError, match="link_mass"):
        Uncertainty(link_mass=1.0)
    with pytest.raises(ConfigurationError, match="noise_q"):
        Uncertainty(noise_q=-1.0)
    with pytest.raises(ConfigurationError, match="delay_periods"):
        Uncertainty(delay_periods=(2, 1))
    with pytest.raises(ConfigurationError, match="unknown uncertainty"):
        Uncertainty.from_mapping({"link_masses": 0.1})
    assert Uncertainty.from_mapping({"delay_periods": 2}).delay_periods == (2, 2)


def test_zero_uncertainty_reproduces_the_nominal_run_exactly(base_scenario: Scenario) -> None:
    scenario = short(base_scenario, 0.2)
    options = campaign.RunOptions(save_series=True)
    rows = campaign.run_batch(scenario, Uncertainty.none(), 5, [(0, CONTROLLERS), (3, CONTROLLERS)], options)
    tracking, learning = options.windows(scenario.t_final)
    for name in CONTROLLERS:
        nominal = scenario.run(name)
        for row in (r for r in rows if r["controller"] == name):
            assert row["status"] == "ok"
            for key, value in nominal.arrays.items():
                np.testing.assert_array_equal(row["_series"][key], value, err_msg=key)
            expected = campaign.run_metrics(nominal, tracking, learning)
            assert {k: row[k] for k in expected} == expected


def test_perturbed_controller_delays_and_adds_seeded_noise() -> None:
    class Echo(PDController):  # tau = q, to read back what the controller measured
        def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
            return np.concatenate([q, dq])[: self.n] + t

    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    inner = Echo(2, Kp=1.0, Kd=1.0)
    plain = [inner.compute(0.1 * k, np.full(2, k), np.zeros(2), ref) for k in range(6)]
    delayed = PerturbedController(inner, delay=2)
    out = [delayed.compute(0.1 * k, np.full(2, k), np.zeros(2), ref) for k in range(6)]
    np.testing.assert_array_equal(out[:2], np.zeros((2, 2)))
    np.testing.assert_array_equal(out[2:], plain[:4])
    noisy = PerturbedController(inner, noise_q=0.01, seed=[1, 2, 1])
    first = [noisy.compute(0.0, np.zeros(2), np.zeros(2), ref) for _ in range(200)]
    noisy.reset()
    second = [noisy.compute(0.0, np.zeros(2), np.zeros(2), ref) for _ in range(200)]
    np.testing.assert_array_equal(first, second)
    assert np.std(first) == pytest.approx(0.01, rel=0.15)


def test_diverging_run_is_a_recorded_failure(base_scenario: Scenario) -> None:
    scenario = short(base_scenario, 0.2)
    options = campaign.RunOptions(simulate_options={"max_joint_velocity": 0.5})
    rows = campaign.run_batch(scenario, Uncertainty(), 0, [(0, ["pd"])], options)
    assert rows[0]["status"] == "diverged" and not rows[0]["success"]
    assert "dq" in rows[0]["reason"] and 0.0 < rows[0]["diverged_time"] <= 0.2


# ---------------------------------------------------------------------------------------------- campaigns
def comparable(store: Path) -> dict[str, list[Any]]:
    table = campaign.load_store(store)
    return table.drop_columns(list(campaign.NONDETERMINISTIC_COLUMNS)).to_pydict()


def test_same_seed_one_or_two_workers_gives_identical_stores(base_scenario: Scenario, tmp_path: Path) -> None:
    scenario = short(base_scenario)
    # one worker with the 6 runs of each controller stepped together; two workers, one run at a time
    one = campaign.run_campaign(scenario, samples=6, seed=11, controllers=CONTROLLERS, store=tmp_path / "one",
                                workers=1, batch_size=6, vectorize=6, progress=False, report=False)
    two = campaign.run_campaign(scenario, samples=6, seed=11, controllers=CONTROLLERS, store=tmp_path / "two",
                                workers=2, batch_size=1, vectorize=1, progress=False)
    assert one.complete and two.complete and one.executed == two.executed == 12
    assert (one.vectorize, two.vectorize) == (6, 1)
    assert len(campaign.part_files(tmp_path / "one")) == 1 and len(campaign.part_files(tmp_path / "two")) == 6
    assert comparable(tmp_path / "one") == comparable(tmp_path / "two")
    workers = set(campaign.load_store(tmp_path / "two").column("worker").to_pylist())
    assert len(workers) == 2  # both workers did share the campaign
    assert two.report is not None and (tmp_path / "two" / "report" / "max_error.png").is_file()
    campaign.run_campaign(scenario, samples=2, seed=12, controllers=["pd"], store=tmp_path / "three",
                          workers=1, progress=False, report=False)
    assert comparable(tmp_path / "three")["max_error_1"] != comparable(tmp_path / "one")["max_error_1"][:2]


def test_killed_worker_loses_no_run_and_duplicates_none(base_scenario: Scenario, cluster: Any,
                                                        tmp_path: Path) -> None:
    from distributed import Client

    counter = tmp_path / "executions.log"
    scenario = short(base_scenario, 0.5, disturbance=CountingDisturbance(str(counter)))
    samples = 16
    killed: list[int] = []
    with Client(cluster.scheduler_address) as observer:
        pids = sorted(observer.run(os.getpid).values())

    def kill_a_worker(done: int, total: int) -> None:  # after the first part: both workers are busy
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    summary = campaign.run_campaign(scenario, samples=samples, seed=2, controllers=CONTROLLERS,
                                    store=tmp_path / "store", scheduler=cluster.scheduler_address,
                                    batch_size=2, progress=False, report=False, on_batch=kill_a_worker)
    with Client(cluster.scheduler_address) as observer:
        deadline = time.monotonic() + 30
        while len(observer.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)  # the nanny restarts the killed worker; later tests want two again
        alive = set(observer.run(os.getpid).values())
    assert killed and killed[0] not in alive
    assert summary.complete and summary.lost_batches == 0
    table = campaign.load_store(tmp_path / "store")
    expected = sorted((i, c) for i in range(samples) for c in CONTROLLERS)
    assert sorted(pairs(table)) == expected  # every run present exactly once
    ran = executions(counter)
    assert ran >= len(expected)
    print(f"killed worker pid {killed[0]} after the first batch; {ran} executions for {len(expected)} stored runs")


def test_interrupted_campaign_resumes_without_redoing_finished_runs(base_scenario: Scenario, cluster: Any,
                                                                    tmp_path: Path) -> None:
    counter = tmp_path / "executions.log"
    scenario = short(base_scenario, 0.3, disturbance=CountingDisturbance(str(counter)))
    store, samples = tmp_path / "store", 12
    options = {"samples": samples, "seed": 4, "controllers": CONTROLLERS, "store": store,
               "scheduler": cluster.scheduler_address, "batch_size": 1, "progress": False, "report": False}

    def interrupt(done: int, total: int) -> None:
        if done >= 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        campaign.run_campaign(scenario, **options, on_batch=interrupt)
    first_parts = {p: p.read_bytes() for p in campaign.part_files(store)}
    done_before = set(pairs(campaign.load_store(store)))
    assert 6 <= len(done_before) < samples * len(CONTROLLERS)
    with pytest.raises(ConfigurationError, match="resume"):
        campaign.run_campaign(scenario, **options)
    before = settled(counter)  # runs in flight at the interruption finish on the workers (and are not stored)
    summary = campaign.run_campaign(scenario, **options, resume=True)
    ran = executions(counter) - before
    missing = samples * len(CONTROLLERS) - len(done_before)
    assert summary.complete and summary.skipped == len(done_before) and summary.executed == missing
    assert ran == missing  # counted by the plant itself: no finished run was redone
    assert all(p.read_bytes() == data for p, data in first_parts.items())  # finished parts untouched
    table = campaign.load_store(store)
    assert sorted(pairs(table)) == sorted((i, c) for i in range(samples) for c in CONTROLLERS)
    again = campaign.run_campaign(scenario, **options, resume=True)
    assert again.executed == 0 and again.complete
    with pytest.raises(ConfigurationError, match="seed"):
        campaign.run_campaign(scenario, **{**options, "seed": 5}, resume=True)


def test_cli_runs_a_campaign_on_the_builtin_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "cli"
    assert cli.main(["campaign", "paper_two_link", "--samples", "1", "--seed", "3", "--out", str(store),
                     "--controllers", "pd", "--workers", "1", "--vectorize", "2", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "pd" in out and f"(--vectorize 2: 0 stepped together, 1 one at a time (1: {batches.ONLY_RUN}))" in out
    table = campaign.load_store(store)
    assert pairs(table) == [(0, "pd")] and table.column("status").to_pylist() == ["ok"]
    assert (store / "report" / "report.html").is_file()
    assert cli.main(["campaign", "paper_two_link", "--samples", "1", "--out", str(tmp_path / "x"),
                     "--controllers", "no_such_law"]) == 2
    assert "no_such_law" in capsys.readouterr().err
    assert cli.main(["campaign", "paper_two_link", "--samples", "1", "--out", str(tmp_path / "y"),
                     "--controllers", "pd", "--vectorize", "0"]) == 2
    assert "vectorize" in capsys.readouterr().err


def test_a_scenario_files_simulation_options_and_wrenches_reach_every_run(tmp_path: Path, cluster: Any) -> None:
    """A file's [simulation] integrator and [[wrench]] tables are not dropped by a campaign (nor by --vectorize)."""
    text = (Path(__file__).resolve().parents[1] / "examples" / "paper_two_link.toml").read_text()
    text = text.replace("duration = 10.0", "duration = 0.2").replace('integrator = "rk4"', 'integrator = "rk2"')
    text += '\n[[wrench]]\nframe = "base"\nframe_of_expression = "world"\nkind = "constant"\n' \
            'value = [0.0, 0.0, 0.0, 0.0, 0.0, 50.0]\n'
    path = tmp_path / "pushed.toml"
    path.write_text(text)
    from ffsr_pin import config, simulate

    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=tmp_path, source=path)
    options = config.run_options(spec)
    assert options["integrator"] == "rk2" and len(options["wrenches"]) == 1
    store = tmp_path / "store"
    campaign.run_campaign(path, samples=2, seed=0, controllers=["pd"], store=store, scheduler=cluster.scheduler_address,
                          uncertainty=Uncertainty.none(), tracking_window=(0.0, 0.2), vectorize=2, progress=False,
                          report=False)
    table = campaign.load_store(store)
    direct = simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=0.2, dt=scenario.dt,
                      disturbance=scenario.disturbance, q0=scenario.q0, dq0=scenario.dq0, **options)
    plain = simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=0.2, dt=scenario.dt,
                     disturbance=scenario.disturbance, q0=scenario.q0, dq0=scenario.dq0)
    from ffsr_pin.campaign.options import run_metrics

    window = (0.0, 0.2)
    expected = run_metrics(direct, window, window)["max_error_1"]
    without = run_metrics(plain, window, window)["max_error_1"]
    assert expected is not None and without is not None and abs(expected - without) > 1e-6 * abs(without)
    assert table.column("max_error_1").to_pylist() == pytest.approx([expected] * 2, rel=1e-12)


def test_a_scenario_files_controller_options_reach_every_run(tmp_path: Path, cluster: Any) -> None:
    """A file's [controller.options] build the controller the file names in a campaign, as `ffsr-pin simulate` builds
    it (config.controller_from_spec), stepped together or alone; the other controllers keep their defaults."""
    text = (Path(__file__).resolve().parents[1] / "examples" / "paper_two_link.toml").read_text()
    text = text.replace("duration = 10.0", "duration = 0.2").replace('name = "paper"', 'name = "robust"')
    text += "\n[controller.options]\nblend_time = 0.5\nrobust_gain_rate = 30.0\n"  # robust's defaults: 1.5 s, 60 1/s
    path = tmp_path / "options.toml"
    path.write_text(text)
    from ffsr_pin import config
    from ffsr_pin.campaign.options import run_metrics

    spec = config.load_spec(path)
    scenario = config.scenario_from_spec(spec, base_dir=tmp_path, source=path)
    window = (0.0, 0.2)

    def expected(controller: Any) -> float:
        value = run_metrics(scenario.run(controller, **config.run_options(spec)), window, window)["max_error_1"]
        assert value is not None
        return value

    with_options = expected(config.controller_from_spec(spec, scenario))
    defaults = expected(build_controller("robust", scenario))
    assert abs(with_options - defaults) > 1e-6 * abs(defaults)  # the options change the runs
    for vectorize in (1, 2):
        store = tmp_path / f"store-{vectorize}"
        campaign.run_campaign(path, samples=2, seed=0, controllers=["robust", "pd"], store=store,
                              scheduler=cluster.scheduler_address, uncertainty=Uncertainty.none(),
                              tracking_window=window, vectorize=vectorize, progress=False, report=False)
        table = campaign.load_store(store).to_pydict()
        got = {(s, c): e for s, c, e in zip(table["sample"], table["controller"], table["max_error_1"], strict=True)}
        assert [got[(i, "robust")] for i in range(2)] == pytest.approx([with_options] * 2, rel=1e-12)
        assert [got[(i, "pd")] for i in range(2)] == pytest.approx([expected(scenario.controller("pd"))] * 2,
                                                                   rel=1e-12)


def test_perturbed_scenario_keeps_the_nominal_model(base_scenario: Scenario) -> None:
    sample = draw_sample(base_scenario.robot, Uncertainty(), 0, 1)
    perturbed = perturbed_scenario(base_scenario, sample)
    assert perturbed.nominal is base_scenario.nominal
    assert perturbed.robot is not base_scenario.robot
    assert perturbed.disturbance.amplitude == pytest.approx(0.1 * sample.disturbance_scale)  # type: ignore[union-attr]
    np.testing.assert_array_equal(perturbed.q0, base_scenario.q0 + sample.q0_error)


# ---------------------------------------------------------------------------------------------- order independence
class Wobbly(Disturbance):
    """A disturbance with memory (against the documented contract, as a user's may be): its value grows per call."""

    amplitude = 0.5

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.full(2, self.amplitude * (self.calls % 97) / 97.0)


def _disturbance_kinds() -> dict[str, Disturbance]:
    from ffsr_pin.disturbances import BoundedRandom, Friction

    return {
        "bounded_random": BoundedRandom([3.0, 2.0], 2, seed=9, hold=0.02),
        "paper": PaperDisturbance(0.1),
        "friction": Friction(viscous=[0.4, 0.2], coulomb=0.5),
        "sum": BoundedRandom([3.0, 2.0], 2, seed=9, hold=0.02) + PaperDisturbance(0.1) + Friction(viscous=0.3),
        "stateful": Wobbly(),
    }


@pytest.mark.parametrize("kind", sorted(_disturbance_kinds()))
def test_a_sample_does_not_depend_on_the_order_samples_ran(base_scenario: Scenario, kind: str) -> None:
    # A worker unpickles the scenario once and runs whatever batches it is given: here one fresh copy per
    # order (as two workers would hold), samples forward in one, backward (and one alone) in the other.
    import pickle

    scenario = short(base_scenario, 0.2, disturbance=_disturbance_kinds()[kind])
    payload = pickle.dumps(scenario)
    options = campaign.RunOptions()
    forward = campaign.run_batch(pickle.loads(payload), Uncertainty(), 6, [(i, CONTROLLERS) for i in range(3)],
                                 options)
    copy = pickle.loads(payload)
    backward = [row for i in (2, 1) for row in campaign.run_batch(copy, Uncertainty(), 6, [(i, CONTROLLERS[::-1])],
                                                                   options)]
    backward += campaign.run_batch(copy, Uncertainty(), 6, [(0, CONTROLLERS)], options)

    def keyed(rows: list[dict[str, Any]]) -> dict[tuple[int, str], dict[str, Any]]:
        return {(r["sample"], r["controller"]): {k: v for k, v in r.items()
                                                 if k not in campaign.NONDETERMINISTIC_COLUMNS} for r in rows}

    a, b = keyed(forward), keyed(backward)
    assert sorted(a) == sorted(b) and len(a) == 6
    assert all(row["status"] == "ok" for row in a.values())
    for key in a:
        assert a[key] == b[key], key  # every stored metric, exactly
    # the samples do differ (the comparison is not vacuous)
    assert a[(0, "pd")]["max_error_1"] != a[(1, "pd")]["max_error_1"]


def test_a_window_too_short_for_the_runs_is_refused_before_any_run(base_scenario: Scenario, tmp_path: Path) -> None:
    scenario = short(base_scenario, 1.0)
    with pytest.raises(ConfigurationError, match=r"tracking window \[3, 10\] s .* holds 0 samples"):
        campaign.run_campaign(scenario, samples=2, seed=0, controllers=["pd"], store=tmp_path / "store",
                              tracking_window=(3.0, 10.0), progress=False, report=False)
    assert not (tmp_path / "store").exists()


def test_a_damaged_store_file_on_resume_is_one_line_naming_it(tmp_path: Path, cluster: Any,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """`campaign --resume` on a truncated campaign.json or part file: one error line naming the file, exit 2, and
    nothing written over (the damaged file, the other parts)."""
    scenario = tmp_path / "short.toml"
    scenario.write_text((Path(__file__).resolve().parents[1] / "examples" / "paper_two_link.toml").read_text()
                        .replace("duration = 10.0", "duration = 0.05"))
    common = [str(scenario), "--controllers", "pd", "--scheduler", cluster.scheduler_address, "--no-progress",
              "--uncertainty", "none", "--quiet"]
    for name in ("manifest", "manifest without keys", "part"):
        store = tmp_path / name.replace(" ", "_")
        assert cli.main(["campaign", *common, "--samples", "2", "--out", str(store)]) == 0
        damaged = store / "campaign.json" if name.startswith("manifest") else campaign.part_files(store)[0]
        damaged.write_bytes(damaged.read_bytes()[:40] if name != "manifest without keys" else b'{"format": 2}')
        before = {p: p.read_bytes() for p in store.rglob("*") if p.is_file()}
        capsys.readouterr()
        assert cli.main(["campaign", *common, "--samples", "3", "--out", str(store), "--resume"]) == 2
        err = capsys.readouterr().err
        assert err.count("ffsr-pin: error: ") == 1 and "Traceback" not in err, err
        assert str(damaged) in err and ("campaign manifest" if name != "part" else "part file") in err, err
        assert {p: p.read_bytes() for p in store.rglob("*") if p.is_file()} == before


#: (what changes, the text edit of the scenario file, a path of the runs' description the refusal names)
RUN_CHANGES = [
    ("integrator", ('integrator = "rk4"', 'integrator = "rk2"'), "simulate_options.integrator"),
    ("divergence bound", ('integrator = "rk4"', 'integrator = "rk4"\nmax_joint_velocity = 50.0'),
     "simulate_options.max_joint_velocity"),
    ("a wrench", ("[simulation]", '[[wrench]]\nframe = "base"\nkind = "constant"\n'
                                 'value = [0.0, 0.0, 0.0, 0.0, 0.0, 5.0]\n\n[simulation]'),
     "simulate_options.wrenches"),
    ("an event", ("[simulation]", '[[event]]\nkind = "switch"\ntime = 0.02\ngains = { Kp = 30.0 }\n\n[simulation]'),
     "scenario.events"),
    ("a target", ("[simulation]", '[target]\nmass = 5.0\nbox = [0.2, 0.2, 0.2]\nposition = [3.0, 0.0, 0.0]\n\n'
                                  '[simulation]'), "scenario.target"),
    ("a shared gain", ("Kp = 20.0", "Kp = 25.0"), "controllers.pd.Kp"),
    ("the nominal model", ('urdf = "two_link_nominal"', 'urdf = "two_link"'), "scenario.nominal"),
    ("the robot", ('[robot]\nurdf = "two_link"', '[robot]\nurdf = "heavier.urdf"'), "scenario.robot.model.inertias"),
    ("the trajectory", ('kind = "paper"  ', 'kind = "quintic"\ngoal = [0.1, 0.2]\nduration = 0.04\n#'),
     "scenario.trajectory"),
    ("the disturbance", ("amplitude = 0.1", "amplitude = 0.2"), "scenario.disturbance.amplitude"),
    ("the initial state", ("\nq = [0.0, 0.0]", "\nq = [0.1, 0.0]"), "scenario.q0"),
]


def test_a_resume_with_any_other_run_option_is_refused_naming_it(tmp_path: Path, cluster: Any,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Whatever changes a run (simulation options, wrenches, events, target, gains, robot, nominal model,
    trajectory, disturbance, initial state, options passed in Python) makes a resume fail naming it, before
    anything runs or is written; the same campaign resumes, and may add a controller."""
    root = Path(__file__).resolve().parents[1]
    text = (root / "examples" / "paper_two_link.toml").read_text().replace("duration = 10.0", "duration = 0.05")
    base = tmp_path / "base.toml"
    base.write_text(text)
    urdf = (root / "src" / "ffsr_pin" / "model" / "urdf" / "two_link.urdf").read_text()
    heavier = urdf.replace('<mass value="10', '<mass value="11', 1)
    assert heavier != urdf
    (tmp_path / "heavier.urdf").write_text(heavier)
    store = tmp_path / "store"
    options = {"samples": 1, "seed": 2, "controllers": ["pd"], "store": store, "uncertainty": Uncertainty.none(),
               "scheduler": cluster.scheduler_address, "progress": False, "report": False}
    assert campaign.run_campaign(base, **options).complete
    written = {p: p.read_bytes() for p in store.rglob("*") if p.is_file()}
    for what, (old, new), named in RUN_CHANGES:
        assert old in text, what
        changed = tmp_path / f"changed_{len(what)}_{what.replace(' ', '_')}.toml"
        changed.write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigurationError, match="cannot resume") as refused:
            campaign.run_campaign(changed, **options, resume=True)
        assert named in str(refused.value), (what, str(refused.value))
    with pytest.raises(ConfigurationError, match=r"cannot resume .*simulate_options\.max_torque: stored \(absent\), "
                                                 r"now 40\.0"):
        campaign.run_campaign(base, **options, resume=True, simulate_options={"max_torque": 40.0})
    assert cli.main(["campaign", str(tmp_path / "changed_10_integrator.toml"), "--samples", "1", "--seed", "2",
                     "--controllers", "pd", "--out", str(store), "--uncertainty", "none", "--resume",
                     "--scheduler", cluster.scheduler_address, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("ffsr-pin: error: ") == 1 and "simulate_options.integrator: stored 'rk4', now 'rk2'" in err, err
    assert {p: p.read_bytes() for p in store.rglob("*") if p.is_file()} == written  # nothing ran, nothing written
    # the same campaign resumes (nothing to run), and a controller may be added
    assert campaign.run_campaign(base, **options, resume=True).executed == 0
    more = campaign.run_campaign(base, **{**options, "controllers": ["pd", "computed_torque"]}, resume=True)
    assert more.executed == 1 and more.complete
