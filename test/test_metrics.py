"""The paper's metrics (reference_code.md §7) on hand-built episodes with hand-computed numbers."""
import math

import numpy as np
import pytest

from crowd_sim_node.metrics import (EpisodeRecord, compute_metrics, discounted_return_per_step,
                                    format_table, outcome_name)

G = 0.9 ** 0.25  # per-step discount: gamma^(dt * v_pref)


def _episodes():
    return [
        EpisodeRecord(case_id=0, outcome="success", time=10.0, rewards=[1.0, 0.0, 10.0], discomfort_steps=2,
                      decision_ms=[1.0, 3.0]),
        EpisodeRecord(case_id=1, outcome="collision", time=5.0, rewards=[-2.5], discomfort_steps=1,
                      decision_ms=[2.0]),
        # A timeout that ended at 29 s still counts 30 s (the nominal limit) in the step total.
        EpisodeRecord(case_id=2, outcome="timeout", time=29.0, rewards=[0.5, 0.5], discomfort_steps=4),
        EpisodeRecord(case_id=3, outcome="success", time=12.0, rewards=[2.0, 10.0], discomfort_steps=0,
                      decision_ms=[6.0]),
    ]


def test_rates_nav_time_and_discomfort_rate():
    m = compute_metrics(_episodes(), time_limit=30.0, time_step=0.25)
    assert m["cases"] == 4
    assert m["success"] == 0.5 and m["collision"] == 0.25 and m["timeout"] == 0.25
    assert m["nav_time"] == pytest.approx(11.0)  # (10 + 12) / 2: successes only
    # steps = (10 + 5 + 30 + 12) / 0.25 = 228; discomfort steps = 2 + 1 + 4 + 0 = 7
    assert m["disc_rate"] == pytest.approx(7 / 228)
    assert m["run_time_ms"] == pytest.approx(3.0)  # (1 + 3 + 2 + 6) / 4 decisions


def test_average_return_is_mean_return_to_go_per_step_then_per_episode():
    m = compute_metrics(_episodes(), time_limit=30.0, time_step=0.25)
    ep0 = ((1 + G * 0 + G ** 2 * 10) + (0 + G * 10) + 10) / 3
    ep1 = -2.5
    ep2 = ((0.5 + G * 0.5) + 0.5) / 2
    ep3 = ((2 + G * 10) + 10) / 2
    expected = (ep0 + ep1 + ep2 + ep3) / 4
    assert G == pytest.approx(0.974003746, abs=1e-9)
    assert expected == pytest.approx(4.7972858, abs=1e-6)  # (10.0756 - 2.5 + 0.7435 + 10.8700) / 4
    assert m["avg_return"] == pytest.approx(expected, rel=1e-12)


def test_discount_follows_time_step_and_v_pref():
    eps = [EpisodeRecord(case_id=0, outcome="success", time=1.0, rewards=[0.0, 10.0], discomfort_steps=0)]
    m = compute_metrics(eps, time_limit=30.0, time_step=0.5, gamma=0.9, v_pref=2.0)
    assert m["avg_return"] == pytest.approx((0.9 ** 1.0 * 10 + 10) / 2)


def test_discounted_return_per_step():
    assert discounted_return_per_step([], 0.9) == 0.0
    assert discounted_return_per_step([4.0], 0.5) == 4.0
    assert discounted_return_per_step([1.0, 2.0, 4.0], 0.5) == pytest.approx(((1 + 1 + 1) + (2 + 2) + 4) / 3)


def test_nav_time_is_the_time_limit_without_successes():
    eps = [EpisodeRecord(case_id=0, outcome="timeout", time=30.0, rewards=[0.0] * 120, discomfort_steps=0),
           EpisodeRecord(case_id=1, outcome="collision", time=2.0, rewards=[0.0] * 7 + [-2.5], discomfort_steps=3)]
    m = compute_metrics(eps, time_limit=30.0, time_step=0.25)
    assert m["nav_time"] == 30.0 and m["success"] == 0.0
    assert m["disc_rate"] == pytest.approx(3 / 128)
    assert math.isnan(m["run_time_ms"])  # no decisions were timed


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="no episodes"):
        compute_metrics([], 30.0, 0.25)
    bad = [EpisodeRecord(case_id=0, outcome="reached", time=1.0, rewards=[1.0], discomfort_steps=0)]
    with pytest.raises(ValueError, match="reached"):
        compute_metrics(bad, 30.0, 0.25)


def test_outcome_names_and_table_layout():
    assert [outcome_name(c) for c in (1, 2, 3)] == ["success", "collision", "timeout"]
    table = format_table([("orca", compute_metrics(_episodes(), 30.0, 0.25))])
    lines = table.splitlines()
    assert "Success" in lines[1] and "Avg. Return" in lines[1] and "Run Time(ms)" in lines[1]
    row = [c.strip() for c in lines[3].strip("|").split("|")]
    assert row == ["orca", "0.500", "0.250", "0.250", "11.00", f"{7 / 228:.3f}", "4.797", "3.00"]
    assert len({len(line) for line in lines}) == 1  # aligned columns


def test_the_running_accumulator_gives_compute_metrics_numbers():
    """MetricsAccumulator (the simulator node's final table, constant memory) equals compute_metrics on the same
    records: outcomes, times, returns, decision times and the social means with their infinite values left out."""
    from crowd_sim_node.metrics import MetricsAccumulator
    from crowd_sim_node.social import SOCIAL_KEYS

    rng = np.random.default_rng(3)
    records = []
    for case in range(200):
        outcome = ["success", "collision", "timeout"][rng.choice(3, p=[0.8, 0.1, 0.1])]
        steps = int(rng.integers(5, 80))
        social = {key: float(rng.uniform(0, 3)) for key in SOCIAL_KEYS}
        if case % 7 == 0:
            social["min_ttc_s"] = math.inf  # never on a collision course
        records.append(EpisodeRecord(case, outcome, 0.25 * steps, list(rng.normal(0, 0.1, steps)),
                                     int(rng.integers(0, 5)), decision_ms=list(rng.uniform(1, 3, steps)),
                                     social=social))
    acc = MetricsAccumulator(30.0, 0.25, v_pref=1.0)
    for r in records:
        acc.add(r)
    got, want = acc.metrics(), compute_metrics(records, 30.0, 0.25, v_pref=1.0)
    assert got.keys() == want.keys() and got["social"].keys() == want["social"].keys()
    for key in want:
        if key != "social":
            assert got[key] == pytest.approx(want[key], rel=1e-12), key
    for key, value in want["social"].items():
        assert got["social"][key] == pytest.approx(value, rel=1e-12), key
    assert got["social"]["min_ttc_s_episodes"] == 200 - 29
    records[5].social = None  # one episode without states: no social means, as compute_metrics
    acc = MetricsAccumulator(30.0, 0.25)
    for r in records:
        acc.add(r)
    assert "social" not in acc.metrics() and "social" not in compute_metrics(records, 30.0, 0.25)
    with pytest.raises(ValueError, match="outcome must be"):
        acc.add(EpisodeRecord(0, "lost", 1.0, [0.0], 0))
