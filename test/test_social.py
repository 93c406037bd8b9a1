"""The social-navigation metrics on hand-built episodes whose values follow from the definitions."""
import math

import numpy as np
import pytest

from crowd_sim_node import SimConfig
from crowd_sim_node.social import SOCIAL_KEYS, format_social, mean_social_metrics, social_metrics

DT = 0.25


def straight_run(steps: int = 32, speed: float = 1.0):
    """The robot from (0, -4) straight up at ``speed`` from rest: positions and velocities of every state."""
    y = -4.0 + speed * DT * np.arange(steps + 1)
    xy = np.column_stack([np.zeros(steps + 1), y])
    vel = np.column_stack([np.zeros(steps + 1), np.r_[0.0, np.full(steps, speed)]])
    return xy, vel


def test_a_straight_run_alone():
    xy, vel = straight_run()
    m = social_metrics(xy, vel, np.zeros((33, 0, 5)), 0.3, (0.0, 4.0), DT)
    assert m["min_distance_m"] == math.inf and m["min_ttc_s"] == math.inf
    assert m["personal_space_0.5_s"] == 0.0 and m["personal_space_1.2_s"] == 0.0
    assert m["path_length_m"] == pytest.approx(8.0) and m["path_ratio"] == pytest.approx(1.0)
    assert m["path_irregularity_rad"] == pytest.approx(0.0)
    # from rest to 1 m/s in the first step: 4 m/s^2 once in 32 steps; the jerk of that start and its end
    assert m["mean_abs_acceleration"] == pytest.approx(4.0 / 32)
    assert m["mean_abs_jerk"] == pytest.approx((4.0 / DT) / 31)


def test_passing_a_standing_human_one_metre_aside():
    xy, vel = straight_run()
    humans = np.zeros((33, 1, 5))
    humans[:, 0] = [1.0, 0.0, 0.0, 0.0, 0.3]
    m = social_metrics(xy, vel, humans, 0.3, (0.0, 4.0), DT)
    assert m["min_distance_m"] == pytest.approx(0.4)  # centres 1 m apart at y = 0, minus 0.3 + 0.3
    # boundaries within 0.5 m while sqrt(1 + y^2) < 1.1, |y| < 0.458: the states at y = -0.25, 0, 0.25
    assert m["personal_space_0.5_s"] == pytest.approx(3 * DT)
    within = np.sqrt(1 + xy[1:, 1] ** 2) - 0.6 < 1.2
    assert m["personal_space_1.2_s"] == pytest.approx(within.sum() * DT)
    assert m["min_ttc_s"] == math.inf  # a parallel pass at 1 m never touches


def test_a_head_on_approach_gives_the_time_to_collision():
    xy = np.array([[0.0, -4.0], [0.0, -3.75]])
    vel = np.array([[0.0, 0.0], [0.0, 1.0]])
    humans = np.array([[[0.0, 2.0, 0.0, -1.0, 0.3]], [[0.0, 1.75, 0.0, -1.0, 0.3]]])
    m = social_metrics(xy, vel, humans, 0.3, (0.0, 4.0), DT)
    # s_0: 6 m apart closing at 1 m/s -> (6 - 0.6) / 1 = 5.4 s; s_1: 5.5 m at 2 m/s -> 2.45 s
    assert m["min_ttc_s"] == pytest.approx(2.45)
    humans[1, 0, 1] = -3.5  # overlapping in s_1
    assert social_metrics(xy, vel, humans, 0.3, (0.0, 4.0), DT)["min_ttc_s"] == 0.0


def test_moving_across_the_goal_direction_is_irregular():
    xy = np.array([[0.0, -4.0], [0.25, -4.0], [0.5, -4.0]])
    vel = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    m = social_metrics(xy, vel, np.zeros((3, 0, 5)), 0.3, (0.0, 4.0), DT)
    # the goal straight up, the robot moving right: ~90 degrees in both steps
    assert m["path_irregularity_rad"] == pytest.approx((math.pi / 2 + math.atan2(8.0, -0.25) - 0.0) / 2, abs=1e-12)
    assert m["path_ratio"] == pytest.approx(0.5 / 8.0)


def test_the_means_skip_the_infinite_values_and_count_them():
    xy, vel = straight_run()
    alone = social_metrics(xy, vel, np.zeros((33, 0, 5)), 0.3, (0.0, 4.0), DT)
    humans = np.zeros((33, 1, 5))
    humans[:, 0] = [1.0, 0.0, 0.0, 0.0, 0.3]
    near = social_metrics(xy, vel, humans, 0.3, (0.0, 4.0), DT)
    mean = mean_social_metrics([alone, near])
    assert set(SOCIAL_KEYS) <= set(mean)
    assert mean["min_distance_m"] == pytest.approx(0.4) and mean["min_distance_m_episodes"] == 1
    assert math.isnan(mean["min_ttc_s"]) and mean["min_ttc_s_episodes"] == 0
    assert mean["personal_space_0.5_s"] == pytest.approx(1.5 * DT)
    assert "min distance 0.40 m" in format_social(mean)


def test_bad_input_is_refused_with_a_message():
    with pytest.raises(ValueError, match="T >= 1"):
        social_metrics(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 0, 5)), 0.3, (0, 4), DT)


def test_evaluate_reports_them_for_every_episode():
    from sg_dqn_nav.evaluate import evaluate
    from sg_dqn_nav.methods import make_policy

    cfg = SimConfig.for_scenario("simple")
    metrics, records = evaluate(make_policy("orca", cfg), cfg, cases=3, progress=False)
    assert all(r.social is not None for r in records)
    assert metrics["social"]["path_length_m"] == pytest.approx(np.mean([r.social["path_length_m"] for r in records]))
    assert metrics["social"]["path_ratio"] >= 0.9  # about 8 m from start to goal
