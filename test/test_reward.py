"""The reward function (reference_code.md §2, design_decisions.md §0) and its closest-approach geometry."""
import math

import numpy as np
import pytest
import torch

from crowd_sim_node.config import RewardConfig
from crowd_sim_node.reward import closest_approach, compute_reward, compute_reward_one

CFG = RewardConfig()
R = 0.3  # robot and human radius


def _step(robot, robot_next, goal, humans, humans_next=None, cfg=CFG, robot_radius=R, mask=None):
    """One unbatched transition; humans are (N, 2) centres."""
    humans = np.asarray(humans, float).reshape(-1, 2)
    humans_next = humans if humans_next is None else np.asarray(humans_next, float).reshape(-1, 2)
    return compute_reward(np.asarray(robot, float), np.asarray(robot_next, float), np.asarray(goal, float),
                          robot_radius, humans, humans_next, np.full(humans.shape[0], R), cfg, human_mask=mask)


# ------------------------------------------------------------------------------------------ geometry
@pytest.mark.parametrize("start, end, expected", [
    ((-1.0, -1.0), (1.0, 1.0), 0.0),            # the segment passes through the origin
    ((-2.0, 0.5), (2.0, 0.5), 0.5),             # perpendicular offset, foot of the perpendicular inside
    ((0.5, -3.0), (0.5, 1.0), 0.5),             # the same, vertical
    ((1.0, 0.0), (3.0, 0.0), 1.0),              # moving away: the start is closest
    ((3.0, 0.0), (1.0, 0.0), 1.0),              # moving closer but stopping short: the end is closest
    ((3.0, 4.0), (6.0, 8.0), 5.0),              # collinear with the origin, start closest
    ((3.0, 4.0), (3.0, 4.0), 5.0),              # zero-length segment: distance to the point
    ((0.0, 0.0), (0.0, 0.0), 0.0),              # zero-length at the origin
    ((-1.0, 1.0), (1.0, 3.0), math.sqrt(2.0)),  # diagonal line y = x + 2: distance 2 / sqrt(2)
])
def test_closest_approach_matches_hand_computed_geometry(start, end, expected):
    assert closest_approach(np.array(start), np.array(end)) == pytest.approx(expected, abs=1e-12)


def test_closest_approach_is_batched_over_leading_axes():
    starts = np.array([[[-1.0, -1.0], [1.0, 0.0]], [[3.0, 4.0], [-2.0, 0.5]]])
    ends = np.array([[[1.0, 1.0], [3.0, 0.0]], [[3.0, 4.0], [2.0, 0.5]]])
    np.testing.assert_allclose(closest_approach(starts, ends), [[0.0, 1.0], [5.0, 0.5]], atol=1e-12)


# -------------------------------------------------------------------------------------- reward terms
def test_no_penalty_when_humans_are_far_and_robot_stands_still():
    r = _step((0, 0), (0, 0), (0, 8), [(5, 0), (0, -6), (-4, 4)])
    assert r.reward == 0.0 and r.shaping == 0.0
    assert not r.collision and not r.reached_goal
    assert r.min_separation == pytest.approx(5 - 0.6)


def test_progress_is_one_tenth_per_metre_towards_the_goal():
    r = _step((0, -4), (0, -3.75), (0, 4), [(10, 10)])
    assert r.reward == pytest.approx(0.1 * 0.25)
    # Moving away costs the same amount.
    r = _step((0, -4), (0, -4.5), (0, 4), [(10, 10)])
    assert r.reward == pytest.approx(-0.1 * 0.5)
    # A sideways step: progress = 0.1 * (8 - sqrt(8^2 + 1^2)).
    r = _step((0, -4), (1, -4), (0, 4), [(10, 10)])
    assert r.reward == pytest.approx(0.1 * (8 - math.sqrt(65)))


def test_discomfort_is_summed_over_every_human_closer_than_0_2m():
    # Static robot at the origin, static humans at centre distances 0.65, 0.7, 0.75 and 0.85 m:
    # separations 0.05, 0.10, 0.15 (all < 0.2) and 0.25 (no penalty).
    humans = [(0.65, 0.0), (0.0, 0.7), (-0.75, 0.0), (0.0, -0.85)]
    r = _step((0, 0), (0, 0), (20, 0), humans)
    expected = 1.25 * (0.05 - 0.2) + 1.25 * (0.10 - 0.2) + 1.25 * (0.15 - 0.2)  # = -0.375
    assert expected == pytest.approx(-0.375)
    assert r.reward == pytest.approx(expected)
    assert r.shaping == pytest.approx(expected)
    assert not r.collision
    assert r.min_separation == pytest.approx(0.05)


def test_discomfort_uses_the_continuous_closest_approach_not_the_end_positions():
    # Human crosses 0.7 m in front of the static robot: 0.1 m separation mid-step, 1.3 m at both ends.
    r = _step((0, 0), (0, 0), (20, 0), [(-1.0, 0.7)], humans_next=[(1.0, 0.7)])
    assert r.min_separation == pytest.approx(0.1)
    assert r.reward == pytest.approx(1.25 * (0.1 - 0.2))


def test_discomfort_adds_to_progress():
    r = _step((0, -4), (0, -3.75), (0, 4), [(0.7, -3.75)])  # relative segment (0.7,0.25)->(0.7,0)
    assert r.min_separation == pytest.approx(0.1)
    assert r.reward == pytest.approx(0.025 + 1.25 * (0.1 - 0.2))


def test_collision_gives_minus_2_5_plus_shaping():
    # A human at 0.5 m: separation -0.1 (overlap). Discomfort 1.25*(-0.1-0.2) still adds (code).
    r = _step((0, -4), (0, -3.75), (0, 4), [(0.5, -3.75)], humans_next=[(0.5, -3.75)])
    assert r.collision
    sep = math.hypot(0.5, 0.0) - 0.6
    assert r.min_separation == pytest.approx(sep)
    assert r.reward == pytest.approx(-2.5 + 0.025 + 1.25 * (sep - 0.2))


def test_collision_is_detected_mid_step_even_when_both_end_positions_are_clear():
    r = _step((0, 0), (0, 0), (20, 0), [(-2.0, 0.0)], humans_next=[(2.0, 0.0)])
    assert r.collision
    assert r.min_separation == pytest.approx(-0.6)


def test_success_gives_10_plus_progress():
    r = _step((0, 3.5), (0, 3.75), (0, 4), [(10, 10)])
    assert r.reached_goal and not r.collision
    assert r.reward == pytest.approx(10 + 0.1 * 0.25)
    assert r.shaping == pytest.approx(0.1 * 0.25)


def test_success_radius_is_strict_0_3m():
    assert _step((0, 3.0), (0, 3.71), (0, 4), []).reached_goal      # 0.29 m from the goal
    assert not _step((0, 3.0), (0, 3.69), (0, 4), []).reached_goal  # 0.31 m from the goal
    assert not _step((0, 3.0), (0, 3.71), (0, 4), [], cfg=RewardConfig.paper_literal()).reached_goal  # 0.2 m


def test_collision_wins_over_reaching_the_goal_in_the_same_step():
    r = _step((0, 3.5), (0, 3.75), (0, 4), [(0.3, 3.75)])  # separation -0.3 - ... overlap
    assert r.collision and r.reached_goal
    sep = r.min_separation
    assert sep < 0
    assert r.reward == pytest.approx(-2.5 + 0.025 + 1.25 * (sep - 0.2))


def test_paper_literal_constants_scale_discomfort_by_0_125():
    r = _step((0, 0), (0, 0), (20, 0), [(0.7, 0.0)], cfg=RewardConfig.paper_literal())
    assert r.reward == pytest.approx(0.125 * (0.1 - 0.2))


def test_without_humans_min_separation_is_infinite():
    r = _step((0, 0), (0, 0.25), (0, 4), [])
    assert math.isinf(r.min_separation) and not r.collision
    assert r.reward == pytest.approx(0.025)


# ---------------------------------------------------------------------------- batching, torch, masks
def _random_batch(seed, B=7, N=6):
    rng = np.random.default_rng(seed)
    robot = rng.uniform(-2, 2, (B, 2))
    robot_next = robot + rng.uniform(-0.25, 0.25, (B, 2))
    goal = robot + rng.uniform(-1.0, 1.0, (B, 2))
    humans = robot[:, None, :] + rng.uniform(-1.5, 1.5, (B, N, 2))
    humans_next = humans + rng.uniform(-0.25, 0.25, (B, N, 2))
    radius = rng.uniform(0.2, 0.4, (B, N))
    mask = rng.random((B, N)) < 0.7
    return robot, robot_next, goal, humans, humans_next, radius, mask


def test_batched_rows_equal_unbatched_calls():
    robot, robot_next, goal, humans, humans_next, radius, _ = _random_batch(0)
    batch = compute_reward(robot, robot_next, goal, R, humans, humans_next, radius, CFG)
    for b in range(robot.shape[0]):
        one = compute_reward(robot[b], robot_next[b], goal[b], R, humans[b], humans_next[b], radius[b], CFG)
        for got, want in zip(batch, one):
            assert got[b] == want


@pytest.mark.parametrize("n_humans", [0, 1, 5, 10, 17])
def test_the_python_float_form_equals_the_array_form_bit_for_bit(n_humans):
    """The single-episode simulator's reward (floats) is the array reward's, to the last bit, for crowds
    packed close enough that several humans add discomfort at once (numpy's summation order)."""
    rng = np.random.default_rng(n_humans)
    seen = {"collision": 0, "several_discomfort": 0, "goal": 0}
    for _ in range(400):
        robot = rng.uniform(-2, 2, 2)
        robot_next = robot + rng.uniform(-0.25, 0.25, 2)
        goal = robot + rng.uniform(-0.6, 0.6, 2)
        humans = robot + rng.uniform(-1.0, 1.0, (n_humans, 2))
        humans_next = humans + rng.uniform(-0.25, 0.25, (n_humans, 2))
        still = rng.random(n_humans) < 0.1
        humans_next[still] = humans[still] + (robot_next - robot)  # no relative motion: the t = 0 branch
        radius = rng.uniform(0.2, 0.4, n_humans)
        want = compute_reward(robot, robot_next, goal, R, humans, humans_next, radius, CFG)
        got = compute_reward_one(tuple(robot.tolist()), tuple(robot_next.tolist()), tuple(goal.tolist()), R,
                                 humans.tolist(), humans_next.tolist(), radius.tolist(), CFG)
        for name in want._fields:
            assert getattr(got, name) == getattr(want, name), name
            assert not isinstance(getattr(got, name), np.ndarray), name
        sep = closest_approach(humans - robot, humans_next - robot_next) - radius - R
        seen["collision"] += bool(want.collision)
        seen["several_discomfort"] += int((sep < CFG.discomfort_dist).sum() > 1)
        seen["goal"] += bool(want.reached_goal)
    if n_humans >= 5:
        assert min(seen.values()) > 5, seen  # every branch ran


@pytest.mark.parametrize("use_mask", [False, True])
def test_torch_tensors_give_the_same_numbers_as_numpy(use_mask):
    arrays = _random_batch(1)
    robot, robot_next, goal, humans, humans_next, radius, mask = arrays
    m = mask if use_mask else None
    ref = compute_reward(robot, robot_next, goal, R, humans, humans_next, radius, CFG, human_mask=m)
    t = [torch.from_numpy(a) for a in arrays]
    out = compute_reward(t[0], t[1], t[2], R, t[3], t[4], t[5], CFG, human_mask=t[6] if use_mask else None)
    assert all(isinstance(x, torch.Tensor) for x in out)
    assert ref.collision.any() and (~ref.collision).any()  # the batch exercises both branches
    for name in ref._fields:
        np.testing.assert_allclose(getattr(out, name).numpy(), getattr(ref, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)


def test_torch_float32_batch_with_extra_leading_axis():
    robot, robot_next, goal, humans, humans_next, radius, _ = _random_batch(2, B=12)
    shape = lambda a: a.reshape((3, 4) + a.shape[1:])  # noqa: E731
    ref = compute_reward(robot, robot_next, goal, R, humans, humans_next, radius, CFG)
    t = [torch.from_numpy(shape(a)).float() for a in (robot, robot_next, goal, humans, humans_next, radius)]
    out = compute_reward(t[0], t[1], t[2], R, t[3], t[4], t[5], CFG)
    assert out.reward.shape == (3, 4)
    np.testing.assert_allclose(out.reward.numpy().reshape(-1), ref.reward, atol=1e-5)


def test_human_mask_ignores_padded_humans():
    # Two real humans far away plus padded humans sitting on the robot: the pads must change nothing.
    robot = np.array([[0.0, 0.0]])
    humans = np.array([[[5.0, 0.0], [0.0, 6.0], [0.0, 0.0], [0.1, 0.0]]])
    mask = np.array([[True, True, False, False]])
    radius = np.full((1, 4), R)
    args = (robot, robot + [0.0, 0.25], np.array([[0.0, 4.0]]), R, humans, humans, radius, CFG)
    masked = compute_reward(*args, human_mask=mask)
    real = compute_reward(robot, robot + [0.0, 0.25], np.array([[0.0, 4.0]]), R, humans[:, :2], humans[:, :2],
                          radius[:, :2], CFG)
    assert not masked.collision[0]
    assert masked.reward[0] == pytest.approx(real.reward[0]) == pytest.approx(0.025)
    assert masked.min_separation[0] == pytest.approx(real.min_separation[0])
    unmasked = compute_reward(*args)
    assert unmasked.collision[0]  # sanity: the pads would collide if they counted


def test_fully_masked_row_has_infinite_separation_and_no_penalty():
    robot = np.zeros((2, 2))
    humans = np.zeros((2, 3, 2))
    mask = np.array([[False] * 3, [True, False, False]])
    r = compute_reward(robot, robot, np.full((2, 2), 3.0), R, humans, humans, np.full((2, 3), R), CFG,
                       human_mask=mask)
    assert math.isinf(r.min_separation[0]) and not r.collision[0] and r.reward[0] == 0.0
    assert r.collision[1]


def test_per_robot_radius_broadcasts_over_humans():
    # Batch size equal to the number of humans must not mix the robot axis with the human axis.
    B = N = 3
    robot = np.zeros((B, 2))
    humans = np.tile([[0.8, 0.0]], (B, N, 1))
    robot_radius = np.array([0.3, 0.3, 0.6])
    r = compute_reward(robot, robot, np.full((B, 2), 5.0), robot_radius, humans, humans, np.full((B, N), R), CFG)
    np.testing.assert_allclose(r.min_separation, [0.2, 0.2, -0.1])
    np.testing.assert_array_equal(r.collision, [False, False, True])
    # B != N works too, and with torch.
    rr = torch.tensor([0.3, 0.6])
    r = compute_reward(torch.zeros(2, 2), torch.zeros(2, 2), torch.full((2, 2), 5.0), rr,
                       torch.tensor([[[0.8, 0.0]] * 3] * 2), torch.tensor([[[0.8, 0.0]] * 3] * 2),
                       torch.full((2, 3), R), CFG)
    np.testing.assert_allclose(r.min_separation.numpy(), [0.2, -0.1], atol=1e-6)
