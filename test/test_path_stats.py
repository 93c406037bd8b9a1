"""benchmarks/path_stats.py: its per-episode numbers agree with the evaluation harness and with each other."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim
from sg_dqn_nav.evaluate import evaluate, run_episode
from sg_dqn_nav.methods import make_policy

_SPEC = importlib.util.spec_from_file_location(
    "path_stats", Path(__file__).resolve().parents[1] / "benchmarks" / "path_stats.py")
path_stats = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(path_stats)


class StandStill:
    """Never moves: every episode times out."""

    name = "stand_still"

    def reset(self) -> None:
        pass

    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        return np.zeros(2)


def test_episode_stats_are_consistent_with_the_trajectory():
    cfg = SimConfig.for_scenario("simple")
    trajectory: list = []
    rec = run_episode(CrowdSim(cfg), make_policy("orca", cfg, None), "test", 3, trajectory)
    nav_time, speed, path, straight, slow = path_stats.episode_path_stats(trajectory, cfg.time_step)
    assert math.isclose(nav_time, rec.time)
    # the robot moves by its velocity times the step, so the path is the mean speed times the time
    assert math.isclose(path, speed * nav_time, rel_tol=1e-9)
    assert path >= straight > 0
    assert 0 <= slow <= len(trajectory) - 1


def test_means_over_successes_match_the_harness():
    cfg = SimConfig.for_scenario("simple")
    policy = make_policy("orca", cfg, None)
    stats = path_stats.path_stats(policy, cfg, cases=6, phase="test", first_case=10)
    _, records = evaluate(policy, cfg, first_case=10, cases=6, phase="test", progress=False)
    times = [r.time for r in records if r.outcome == "success"]
    assert stats["successes"] == len(times) > 0
    assert math.isclose(stats["nav_time"], float(np.mean(times)))
    assert stats["path"] >= stats["straight"]


def test_no_success_gives_nan_not_an_error():
    cfg = SimConfig.for_scenario("simple")
    stats = path_stats.path_stats(StandStill(), cfg, cases=2, phase="val")
    assert stats["successes"] == 0
    assert all(math.isnan(stats[k]) for k in ("nav_time", "speed", "path", "straight", "slow_steps"))


def test_waiting_split_counts_every_episode_and_its_collisions():
    cfg = SimConfig.for_scenario("simple")
    policy = make_policy("orca", cfg, None)
    split = path_stats.waiting_and_collisions(policy, cfg, cases=6, phase="test", first_case=10)
    _, records = evaluate(policy, cfg, first_case=10, cases=6, phase="test", progress=False)
    assert split["waited"] + split["others"] == 6
    assert split["waited_collisions"] + split["others_collisions"] == sum(r.outcome == "collision" for r in records)


def test_a_robot_that_never_moves_always_waited():
    cfg = SimConfig.for_scenario("simple")
    split = path_stats.waiting_and_collisions(StandStill(), cfg, cases=2, phase="val")
    assert (split["waited"], split["others"]) == (2, 0)
    assert split["waited_rate"] == 0.0 and math.isnan(split["others_rate"])


def test_waiting_split_refuses_a_threshold_below_one_step():
    cfg = SimConfig.for_scenario("simple")
    with pytest.raises(ValueError, match="wait_steps"):
        path_stats.waiting_and_collisions(StandStill(), cfg, cases=1, wait_steps=0)


def test_constant_velocity_variant_keeps_the_value_network_and_drops_the_predictor():
    cfg = SimConfig.for_scenario("complex")
    trained = make_policy("mp_rgl", cfg, None)
    variant = path_stats.without_predictor(trained)
    assert variant.checkpoint.value_net is trained.checkpoint.value_net
    assert trained.checkpoint.predictor is not None and variant.checkpoint.predictor is None
    assert variant.lookahead.predictor is None
    # the humans' next states now come from constant velocity: the action values change, the network does not
    gen = torch.Generator().manual_seed(0)
    robot, humans = torch.randn(1, 9, generator=gen), torch.randn(1, 5, 5, generator=gen)
    robot[:, 4], humans[..., 4] = 0.3, 0.3  # radii (m)
    mask = torch.ones(1, 5, dtype=torch.bool)
    with torch.no_grad():
        assert not torch.allclose(trained.lookahead.action_values(robot, humans, mask),
                                  variant.lookahead.action_values(robot, humans, mask))
    # it still drives: one episode runs to an outcome
    assert run_episode(CrowdSim(cfg), variant, "val", 0).outcome in ("success", "collision", "timeout")


@pytest.mark.parametrize("name", ["lm_sarl", "orca"])
def test_constant_velocity_variant_refuses_a_policy_without_a_predictor(name):
    cfg = SimConfig.for_scenario("simple")
    with pytest.raises(ValueError, match="no motion predictor"):
        path_stats.without_predictor(make_policy(name, cfg, None))
