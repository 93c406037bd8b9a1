"""Scenario rules (reference_code.md §1): circle and square crossing, 0.8 m rejection, re-goals, seeding."""
import math

import numpy as np
import pytest

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim
from crowd_sim_node.scenarios import case_rng, generate_crowd

SIMPLE = SimConfig.for_scenario("simple")
COMPLEX = SimConfig.for_scenario("complex")
MIN_GAP = 0.8  # human radius + other radius + discomfort distance
ROBOT_START = np.array([0.0, -4.0])
ROBOT_GOAL = np.array([0.0, 4.0])
N_CASES = 300


def _crowd(cfg, phase, case_id):
    return generate_crowd(case_rng(phase, case_id), cfg)


def _chebyshev_distance_to_circle(point, radius=4.0, n_angles=20_000):
    """min over angles a of max(|px - r cos a|, |py - r sin a|): <= 0.5 iff the point is in circle + box."""
    a = np.linspace(0, 2 * math.pi, n_angles, endpoint=False)
    return np.min(np.maximum(np.abs(point[0] - radius * np.cos(a)), np.abs(point[1] - radius * np.sin(a))))


def _dist(a, b):
    return float(np.hypot(*(np.asarray(a) - np.asarray(b))))


def test_scenario_presets_have_the_papers_human_counts():
    assert (SIMPLE.circle_humans, SIMPLE.square_humans, SIMPLE.human_num) == (5, 0, 5)
    assert (COMPLEX.circle_humans, COMPLEX.square_humans, COMPLEX.human_num) == (5, 5, 10)
    assert _crowd(COMPLEX, "test", 0).position.shape == (10, 2)
    with pytest.raises(ValueError, match="unknown scenario"):
        SimConfig.for_scenario("crowded")


@pytest.mark.parametrize("cfg", [SIMPLE, COMPLEX], ids=["simple", "complex"])
def test_circle_humans_start_in_the_noise_box_of_the_circle_with_antipodal_goal(cfg):
    for case in range(60):
        crowd = _crowd(cfg, "test", case)
        for i in range(cfg.circle_humans):
            start, goal = crowd.position[i], crowd.goal[i]
            assert np.array_equal(goal, -start), (case, i)
            assert 4 - 0.5 * math.sqrt(2) - 1e-9 <= np.hypot(*start) <= 4 + 0.5 * math.sqrt(2) + 1e-9
            assert _chebyshev_distance_to_circle(start) <= 0.5 + 1e-3, (case, i, start)


def test_circle_start_noise_fills_the_box():
    # The +-0.5 m noise is really used: radii spread over most of [4 - 0.5, 4 + 0.5] and beyond 4 +- 0.5.
    radii = np.array([np.hypot(*p) for c in range(N_CASES) for p in _crowd(SIMPLE, "train", c).position])
    assert radii.min() < 3.6 and radii.max() > 4.4
    assert radii.max() > 4.5 or radii.min() < 3.5  # box corners reach beyond the annulus of width 1


@pytest.mark.parametrize("cfg", [SIMPLE, COMPLEX], ids=["simple", "complex"])
def test_every_circle_start_is_0_8m_from_every_earlier_position_and_goal(cfg):
    closest = math.inf
    for phase in ("train", "val", "test"):
        for case in range(N_CASES // 3):
            crowd = _crowd(cfg, phase, case)
            positions, goals = [ROBOT_START], [ROBOT_GOAL]
            for i in range(cfg.human_num):
                start, goal = crowd.position[i], crowd.goal[i]
                if i < cfg.circle_humans:
                    for other in positions + goals:
                        d = _dist(start, other)
                        closest = min(closest, d)
                        assert d >= MIN_GAP, (phase, case, i, start, other)
                positions.append(start)
                goals.append(goal)
    assert closest < 1.0  # the rejection really binds in some cases


def test_square_humans_cross_the_square_from_one_side_to_the_other():
    sides = []
    for case in range(N_CASES):
        crowd = _crowd(COMPLEX, "test", case)
        for i in range(5, 10):
            start, goal = crowd.position[i], crowd.goal[i]
            assert np.all(np.abs(start) <= 5.0) and np.all(np.abs(goal) <= 5.0), (case, i)
            assert start[0] * goal[0] <= 0.0, (case, i, start, goal)  # x on opposite sides
            assert not np.array_equal(goal, -start)
            sides.append(np.sign(start[0]))
    sides = np.array(sides)
    assert 0.4 < np.mean(sides > 0) < 0.6  # each side with probability 1/2


def test_square_starts_avoid_positions_and_square_goals_avoid_goals():
    for case in range(N_CASES):
        crowd = _crowd(COMPLEX, "val", case)
        positions = [ROBOT_START] + list(crowd.position)
        goals = [ROBOT_GOAL] + list(crowd.goal)
        for i in range(5, 10):
            k = i + 1  # index in the agent lists (robot first)
            assert all(_dist(positions[k], p) >= MIN_GAP for p in positions[:k]), (case, i)
            assert all(_dist(goals[k], g) >= MIN_GAP for g in goals[:k]), (case, i)


# ------------------------------------------------------------------------------------------ re-goals
def _sim_with_human_on_goal(cfg, case_id, human):
    """A CrowdSim whose robot is parked far away (so it cannot collide) and whose human ``human``
    stands on its own goal; returns (sim, old goal)."""
    sim = CrowdSim(cfg)
    obs = sim.reset("test", case_id)
    crowd = np.hstack([obs.humans[:, 0:2], sim.human_goals])
    crowd[human, 0:2] = crowd[human, 2:4]
    sim.reset_to(crowd, robot_start=(20.0, 20.0), robot_goal=(20.0, 40.0))
    return sim, crowd[human, 2:4].copy()


def _check_new_goal(sim, human, old_goal):
    goals = sim.human_goals
    new = goals[human]
    assert not np.array_equal(new, old_goal)
    assert 4 - 0.5 * math.sqrt(2) - 1e-9 <= np.hypot(*new) <= 4 + 0.5 * math.sqrt(2) + 1e-9
    assert _chebyshev_distance_to_circle(new) <= 0.5 + 1e-3
    others = [sim.observe().robot[5:7]] + [goals[j] for j in range(len(goals)) if j != human]
    for g in others + [old_goal]:
        assert _dist(new, g) >= MIN_GAP


@pytest.mark.parametrize("cfg, case_id, human", [(SIMPLE, 3, 0), (SIMPLE, 11, 2), (COMPLEX, 10, 7)],
                         ids=["simple-h0", "simple-h2", "complex-square-h7"])
def test_new_goal_after_exactly_two_steps_at_the_goal(cfg, case_id, human):
    sim, old_goal = _sim_with_human_on_goal(cfg, case_id, human)
    others_before = np.delete(sim.human_goals, human, axis=0)
    sim.step((0.0, 0.0))
    assert _dist(sim.observe().humans[human, :2], old_goal) < 0.3  # still at the goal after step 1
    assert np.array_equal(sim.human_goals[human], old_goal)        # ...but no new goal yet
    assert len(sim.turning_points[human]) == 1
    sim.step((0.0, 0.0))
    assert _dist(sim.observe().humans[human, :2], old_goal) < 0.3
    _check_new_goal(sim, human, old_goal)
    # The turning point is where the human stood when it received the goal.
    assert len(sim.turning_points[human]) == 2
    assert np.array_equal(sim.turning_points[human][1], sim.observe().humans[human, :2])
    # No one else got a new goal.
    np.testing.assert_array_equal(np.delete(sim.human_goals, human, axis=0), others_before)


@pytest.mark.parametrize("counting, new_goal_on", [("since_regoal", 3), ("consecutive", 4)])
def test_steps_at_the_goal_count_since_the_last_goal_or_consecutively(counting, new_goal_on):
    # At the goal, away, at the goal, at the goal: the reference (since_regoal) counts the 1st and the
    # 3rd step and gives the new goal on the 3rd; 'consecutive' restarts the count away, new goal on the 4th.
    # Leaving the goal without a new goal only happens when other humans push; it is staged here by
    # moving the human in the simulator's state (white box), since the rule is what is under test.
    cfg = SimConfig.for_scenario("simple", regoal_count=counting)
    sim, old_goal = _sim_with_human_on_goal(cfg, 3, 0)
    b = sim._batch
    for step, place in enumerate((old_goal, old_goal + (2.0, 0.0), old_goal, old_goal), start=1):
        b.human_pos[0, 0] = place
        b.human_vel[0, 0] = 0.0
        res = sim.step((0.0, 0.0))
        assert bool(res.regoaled[0]) == (step == new_goal_on), step
        if step == new_goal_on:
            _check_new_goal(sim, 0, old_goal)
            return
        assert np.array_equal(sim.human_goals[0], old_goal), step
    raise AssertionError("no new goal")


def test_a_new_goal_sets_the_human_velocity_to_zero():
    # Reference: human.set(px, py, gx, gy, 0, 0, 0); the next ORCA step starts from rest.
    for resets in (True, False):
        cfg = SimConfig.for_scenario("simple", regoal_resets_velocity=resets)
        sim = CrowdSim(cfg)
        obs = sim.reset("test", 3)
        crowd = np.hstack([obs.humans[:, 0:2], sim.human_goals])
        crowd[0, 0:2] = crowd[0, 2:4] + (0.1, 0.0)  # near its goal: a small velocity towards it
        sim.reset_to(crowd, robot_start=(20.0, 20.0), robot_goal=(20.0, 40.0))
        sim.step((0.0, 0.0))
        res = sim.step((0.0, 0.0))
        assert res.regoaled[0]
        speed = np.hypot(*res.observation.humans[0, 2:4])
        assert (speed == 0.0) == resets, (resets, speed)


def test_re_goal_can_be_switched_off():
    cfg = SimConfig.for_scenario("simple", regoal=False)
    sim, old_goal = _sim_with_human_on_goal(cfg, 3, 0)
    for _ in range(5):
        sim.step((0.0, 0.0))
    assert np.array_equal(sim.human_goals[0], old_goal)


def test_humans_keep_walking_with_new_goals_in_a_long_episode():
    sim = CrowdSim(SIMPLE)
    obs = sim.reset("test", 0)
    sim.reset_to(np.hstack([obs.humans[:, 0:2], sim.human_goals]), robot_start=(20.0, 20.0), robot_goal=(20.0, 40.0))
    initial_goals = sim.human_goals
    while not sim.done:
        sim.step((0.0, 0.0))
    assert all(len(tp) >= 2 for tp in sim.turning_points)  # every human turned at least once in 30 s
    assert not np.array_equal(sim.human_goals, initial_goals)


# --------------------------------------------------------------------------------------- seeding
def test_same_phase_and_case_id_give_the_same_crowd():
    for cfg in (SIMPLE, COMPLEX):
        for case in (0, 1, 999):
            a, b = _crowd(cfg, "test", case), _crowd(cfg, "test", case)
            assert np.array_equal(a.position, b.position) and np.array_equal(a.goal, b.goal)


def test_different_case_ids_give_different_crowds():
    crowds = {_crowd(SIMPLE, "test", c).position.tobytes() for c in range(200)}
    assert len(crowds) == 200


def test_train_val_and_test_crowds_are_disjoint():
    ids = range(200)
    by_phase = {p: {_crowd(SIMPLE, p, c).position.tobytes() for c in ids} for p in ("train", "val", "test")}
    assert all(len(s) == 200 for s in by_phase.values())
    assert not by_phase["test"] & by_phase["val"]
    assert not by_phase["test"] & by_phase["train"]
    assert not by_phase["val"] & by_phase["train"]
    # The same id in two phases is a different crowd (not a shifted copy either: no shared human).
    for c in range(50):
        t, v = _crowd(SIMPLE, "test", c).position, _crowd(SIMPLE, "val", c).position
        assert not any(np.array_equal(p, q) for p in t for q in v)


@pytest.mark.parametrize("phase, case_id", [("exam", 0), ("test", -1), ("test", 1.5)])
def test_bad_phase_or_case_id_is_rejected(phase, case_id):
    with pytest.raises(ValueError):
        case_rng(phase, case_id)
