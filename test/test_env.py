"""The crowd simulator: episode rules, determinism, and batched == single-episode stepping."""
import math

import numpy as np
import pytest

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import BatchCrowdSim, CrowdSim, Outcome
from crowd_sim_node.scenarios import case_rng, generate_crowd

SIMPLE = SimConfig.for_scenario("simple")
COMPLEX = SimConfig.for_scenario("complex")


def _park_robot(sim: CrowdSim, pos=(20.0, 20.0), goal=(20.0, 40.0)):
    """Restart the current crowd of ``sim`` (just reset) with the robot out of the crowd's area, where
    no human can reach it."""
    obs = sim.observe()
    sim.reset_to(np.hstack([obs.humans[:, 0:2], sim.human_goals]), robot_start=pos, robot_goal=goal)


def _random_actions(rng, n, max_speed=1.3):
    """(n, 2) velocities, uniform in a disc; some above v_pref = 1."""
    angle = rng.uniform(0, 2 * math.pi, n)
    speed = max_speed * np.sqrt(rng.random(n))
    return np.stack([speed * np.cos(angle), speed * np.sin(angle)], -1)


# ------------------------------------------------------------------------------------- episode rules
def test_reset_puts_robot_at_start_and_humans_at_the_case_crowd():
    sim = CrowdSim(SIMPLE)
    obs = sim.reset("test", 4)
    np.testing.assert_array_equal(obs.robot, [0, -4, 0, 0, 0.3, 0, 4, 1.0, math.pi / 2])
    crowd = generate_crowd(case_rng("test", 4), SIMPLE)
    np.testing.assert_array_equal(obs.humans[:, 0:2], crowd.position)
    np.testing.assert_array_equal(obs.humans[:, 2:4], 0.0)
    np.testing.assert_array_equal(obs.humans[:, 4], 0.3)
    np.testing.assert_array_equal(sim.human_goals, crowd.goal)
    assert sim.time == 0.0 and not sim.done


@pytest.mark.parametrize("rule, steps", [("reference", 117), ("time_limit", 120)])
def test_timeout_step_with_only_shaping_reward(rule, steps):
    # reference: the step starting at 29 s (time_limit - 1) times out, i.e. the 117th, ending at 29.25 s.
    cfg = SimConfig.for_scenario("simple", timeout_rule=rule)
    sim = CrowdSim(cfg)
    sim.reset("test", 0)
    _park_robot(sim)
    assert cfg.max_steps == steps
    for k in range(1, steps + 1):
        res = sim.step((0.0, 0.5))  # towards the goal, too slow to reach it (15 m of 20 m)
        # progress 0.1 * 0.125 m every step, the timeout step included, and no terminal term
        assert res.reward == pytest.approx(0.1 * 0.5 * 0.25)
        assert res.time == pytest.approx(0.25 * k)
        if k < steps:
            assert not res.done and res.outcome == Outcome.RUNNING
    assert res.done and res.outcome == Outcome.TIMEOUT and res.time == 0.25 * steps
    assert sim.done


def test_default_timeout_rule_is_the_reference_one():
    assert SIMPLE.timeout_rule == "reference" and SIMPLE.max_steps == 117 and COMPLEX.max_steps == 117
    # The rule for other settings: the first step that starts at >= time_limit - 1 s.
    assert SimConfig(time_limit=10.0, time_step=0.1).max_steps == 91
    assert SimConfig(time_limit=29.9).max_steps == 117  # the step starting at 29.0 s (28.75 < 28.9)
    with pytest.raises(ValueError, match="timeout_rule"):
        SimConfig(timeout_rule="29s")
    with pytest.raises(ValueError, match="exceed 1 s"):
        SimConfig(time_limit=1.0)


def test_timeout_wins_over_collision_on_the_last_step():
    # One human standing on its goal 0.7 m beside the parked robot; the robot waits, then steps into it
    # on the timeout step.
    cfg = SimConfig.for_scenario("simple", circle_humans=1, regoal=False)
    sim = CrowdSim(cfg)
    sim.reset_to([[20.7, 20.0, 20.7, 20.0]], robot_start=(20.0, 20.0), robot_goal=(20.0, 40.0))
    for _ in range(cfg.max_steps - 1):
        assert not sim.step((0.0, 0.0)).done
    res = sim.step((1.0, 0.0))
    assert res.min_separation == pytest.approx(0.45 - 0.6)  # a collision happened ...
    assert res.outcome == Outcome.TIMEOUT  # ... but the timeout has priority (reference code)
    # The reward is shaping only: progress (slightly negative: the robot moved sideways) plus discomfort.
    progress = 0.1 * (20.0 - math.hypot(0.25, 20.0))
    assert res.reward == pytest.approx(progress + 1.25 * (res.min_separation - 0.2))
    assert not res.discomfort  # the terminal step is not a discomfort step


def test_collision_ends_the_episode_with_minus_2_5():
    sim = CrowdSim(SIMPLE)
    obs = sim.reset("test", 0)
    crowd = np.hstack([obs.humans[:, 0:2], sim.human_goals])
    crowd[0] = (0.4, -4.0, 0.4, -4.0)  # human 0 stands 0.4 m beside the robot's start
    sim.reset_to(crowd)
    res = sim.step((0.0, 0.0))
    assert res.done and res.outcome == Outcome.COLLISION
    assert res.min_separation < 0
    # Robot stood still (no progress); the other humans of case 0 are far: collision + own discomfort.
    assert res.reward == pytest.approx(-2.5 + 1.25 * (res.min_separation - 0.2), abs=1e-12)
    with pytest.raises(RuntimeError):
        sim.step((0.0, 0.0))


def test_success_when_the_step_ends_within_0_3m_of_the_goal():
    sim = CrowdSim(SIMPLE)
    sim.reset("test", 0)
    _park_robot(sim, pos=(20.0, 20.0), goal=(20.0, 20.54))
    res = sim.step((0.0, 1.0))  # ends 0.29 m from the goal
    assert res.done and res.outcome == Outcome.SUCCESS
    assert res.reward == pytest.approx(10.0 + 0.1 * 0.25)
    assert res.time == 0.25


def test_no_success_when_the_step_ends_just_outside_0_3m():
    sim = CrowdSim(SIMPLE)
    sim.reset("test", 0)
    _park_robot(sim, pos=(20.0, 20.0), goal=(20.0, 20.56))
    res = sim.step((0.0, 1.0))  # ends 0.31 m from the goal
    assert not res.done and res.outcome == Outcome.RUNNING
    assert res.reward == pytest.approx(0.1 * 0.25)


def test_straight_line_episode_succeeds_at_the_first_step_within_the_goal_radius():
    # Case 21 (test, simple) lets the robot drive straight to its goal at 1 m/s untouched.
    sim = CrowdSim(SIMPLE)
    sim.reset("test", 21)
    for steps in range(1, 40):  # noqa: B007 (the count after the loop is the point)
        res = sim.step((0.0, 1.0))
        if res.done:
            break
    assert res.outcome == Outcome.SUCCESS
    # 7.75 m travelled: 0.25 m from the goal (7.5 m would leave 0.5 m).
    assert steps == 31 and res.time == pytest.approx(7.75)
    np.testing.assert_allclose(res.observation.robot[0:2], (0.0, 3.75), atol=1e-12)


def test_stepping_after_the_end_raises_runtime_error():
    sim = CrowdSim(SIMPLE)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step((0.0, 0.0))  # never started
    sim.reset("test", 0)
    _park_robot(sim, goal=(20.0, 20.2))
    assert sim.step((0.0, 0.0)).outcome == Outcome.SUCCESS
    with pytest.raises(RuntimeError, match="reset"):
        sim.step((0.0, 0.0))
    sim.reset("test", 0)  # a reset makes it usable again
    sim.step((0.0, 0.0))


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0)])
def test_non_finite_action_raises_value_error(bad):
    sim = CrowdSim(SIMPLE)
    sim.reset("test", 0)
    before = sim.observe()
    with pytest.raises(ValueError, match="NaN or inf"):
        sim.step(bad)
    # The state did not move.
    after = sim.observe()
    np.testing.assert_array_equal(before.robot, after.robot)
    np.testing.assert_array_equal(before.humans, after.humans)
    assert sim.time == 0.0


@pytest.mark.parametrize("bad", [(0.1, 0.2, 0.3), (0.5,), "ab", None, ("x", 0.0), np.zeros((1, 2))])
def test_a_velocity_that_is_not_two_numbers_is_refused_and_nothing_moves(bad):
    sim = CrowdSim(SIMPLE)
    before = sim.reset("test", 0)
    with pytest.raises(ValueError, match=r"velocity must be \(vx, vy\) in m/s"):
        sim.step(bad)
    np.testing.assert_array_equal(before.humans, sim.observe().humans)
    assert sim.time == 0.0 and sim.step(np.array([0.1, 0.0])).time == 0.25


def test_batched_actions_of_the_wrong_shape_are_rejected():
    sim = BatchCrowdSim(SIMPLE, 3)
    sim.reset("test", [0, 1, 2])
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        sim.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="3 case ids"):
        sim.reset("test", [0, 1])


def test_speeds_above_v_pref_are_scaled_to_v_pref():
    sim = CrowdSim(SIMPLE)
    sim.reset("test", 0)
    _park_robot(sim)
    res = sim.step((3.0, 4.0))  # 5 m/s -> (0.6, 0.8)
    np.testing.assert_allclose(res.observation.robot[2:4], (0.6, 0.8), atol=1e-12)
    np.testing.assert_allclose(res.observation.robot[0:2], (20.15, 20.2), atol=1e-12)
    res = sim.step((0.3, -0.4))  # below v_pref: unchanged
    np.testing.assert_allclose(res.observation.robot[2:4], (0.3, -0.4), atol=1e-15)
    res = sim.step((-1.0, 0.0))  # exactly v_pref: unchanged
    np.testing.assert_array_equal(res.observation.robot[2:4], (-1.0, 0.0))


def test_humans_move_with_orca_and_ignore_the_robot():
    # The robot stands in a human's path; the human does not yield (the robot is invisible).
    cfg = SimConfig.for_scenario("simple", circle_humans=1)
    sim = CrowdSim(cfg)
    sim.reset_to([[-3.0, 0.0, 3.0, 0.0]], robot_start=(-1.0, 0.0), robot_goal=(-1.0, 8.0))
    for k in range(1, 7):
        res = sim.step((0.0, 0.0))
        np.testing.assert_allclose(res.observation.humans[0, 0:4], (-3.0 + 0.25 * k, 0.0, 1.0, 0.0), atol=1e-6)
        if k == 5:  # 0.75 m apart: discomfort, not yet a collision
            assert res.outcome == Outcome.RUNNING and res.discomfort
            assert res.min_separation == pytest.approx(0.15, abs=1e-6)
    # Step 6 ends 0.5 m apart: the human walked into the robot.
    assert res.outcome == Outcome.COLLISION
    assert res.min_separation == pytest.approx(-0.1, abs=1e-6)


# --------------------------------------------------------------------------------------- determinism
def _run(cfg, phase, case_id, actions, park=False):
    sim = CrowdSim(cfg)
    obs = sim.reset(phase, case_id)
    if park:
        _park_robot(sim)
        obs = sim.observe()
    traj = [(obs.robot.copy(), obs.humans.copy(), sim.human_goals)]
    results = []
    for a in actions:
        res = sim.step(a)
        traj.append((res.observation.robot.copy(), res.observation.humans.copy(), sim.human_goals))
        results.append((res.reward, res.outcome, res.min_separation, res.discomfort, res.time))
        if res.done:
            break
    return traj, results, [len(tp) for tp in sim.turning_points]


@pytest.mark.parametrize("cfg", [SIMPLE, COMPLEX], ids=["simple", "complex"])
def test_same_case_and_actions_give_identical_trajectories(cfg):
    actions = _random_actions(np.random.default_rng(5), 120, max_speed=1.0)
    a = _run(cfg, "train", 17, actions)
    b = _run(cfg, "train", 17, actions)
    assert len(a[0]) == len(b[0]) > 1
    for (ra, ha, ga), (rb, hb, gb) in zip(a[0], b[0]):
        assert np.array_equal(ra, rb) and np.array_equal(ha, hb) and np.array_equal(ga, gb)
    assert a[1] == b[1]


def test_identical_full_length_trajectories_include_identical_re_goals():
    actions = _random_actions(np.random.default_rng(6), 120, max_speed=0.3)
    a = _run(COMPLEX, "test", 2, actions, park=True)
    b = _run(COMPLEX, "test", 2, actions, park=True)
    assert len(a[0]) == COMPLEX.max_steps + 1 and a[1][-1][1] == Outcome.TIMEOUT
    assert sum(a[2]) > 10  # several humans received new goals
    assert a[2] == b[2]
    for (ra, ha, ga), (rb, hb, gb) in zip(a[0], b[0]):
        assert np.array_equal(ra, rb) and np.array_equal(ha, hb) and np.array_equal(ga, gb)
    assert a[1] == b[1]


def test_a_reused_simulator_replays_a_case_identically():
    # Episode history (another case in between) must not leak into the next episode.
    actions = _random_actions(np.random.default_rng(7), 60, max_speed=1.0)
    fresh = _run(SIMPLE, "val", 3, actions)
    sim = CrowdSim(SIMPLE)
    sim.reset("val", 8)
    for a in actions[:30]:
        if sim.step(a).done:
            break
    obs = sim.reset("val", 3)
    np.testing.assert_array_equal(obs.humans, fresh[0][0][1])
    for k, a in enumerate(actions):
        res = sim.step(a)
        assert np.array_equal(res.observation.humans, fresh[0][k + 1][1])
        assert (res.reward, res.outcome) == fresh[1][k][:2]
        if res.done:
            break


def test_different_cases_and_phases_give_different_initial_crowds():
    sim = CrowdSim(SIMPLE)
    h0 = sim.reset("test", 0).humans.copy()
    h1 = sim.reset("test", 1).humans.copy()
    hv = sim.reset("val", 0).humans.copy()
    ht = sim.reset("train", 0).humans.copy()
    assert not np.array_equal(h0, h1)
    assert not np.array_equal(h0, hv) and not np.array_equal(h0, ht) and not np.array_equal(hv, ht)


# ----------------------------------------------------------------------------------- batched == single
def _assert_same_step(b, bobs, breward, bdone, binfo, res):
    assert np.array_equal(bobs.robot[b], res.observation.robot), b
    assert np.array_equal(bobs.humans[b], res.observation.humans), b
    assert breward[b] == res.reward, b
    assert bool(bdone[b]) == res.done, b
    assert int(binfo.outcome[b]) == int(res.outcome), b
    assert binfo.min_separation[b] == res.min_separation, b
    assert bool(binfo.discomfort[b]) == res.discomfort, b
    assert binfo.time[b] == res.time, b


UNICYCLE = SimConfig.for_scenario("complex", robot_kinematics="unicycle", rotation_constraint=math.pi / 4)


@pytest.mark.parametrize("cfg,longest", [(SIMPLE, 40), (COMPLEX, 40), (UNICYCLE, 10)],
                         ids=["simple", "complex", "unicycle"])
def test_batch_equals_separate_single_episodes_step_for_step(cfg, longest):
    """(A unicycle robot under random commands collides sooner: its episodes are shorter.)"""
    B = 6
    case_ids = [0, 7, 3, 42, 11, 5]
    stop_at = [120, 9, 40, 25, 70, 3]  # the batch switches episode b off from step stop_at[b]
    rng = np.random.default_rng(123)
    batch = BatchCrowdSim(cfg, B)
    bobs = batch.reset("train", case_ids)
    singles = [CrowdSim(cfg) for _ in range(B)]
    for b, s in enumerate(singles):
        obs = s.reset("train", case_ids[b])
        assert np.array_equal(obs.robot, bobs.robot[b]) and np.array_equal(obs.humans, bobs.humans[b])
    outcomes = set()
    steps_taken = np.zeros(B, int)
    for t in range(130):
        actions = _random_actions(rng, B)
        # Off after stop_at, plus random pauses (an inactive episode must simply not advance).
        active = (t < np.array(stop_at)) & (rng.random(B) < 0.85)
        before = batch.observe()
        bobs, breward, bdone, binfo = batch.step(actions, active)
        for b in range(B):
            if active[b] and not singles[b].done:
                res = singles[b].step(actions[b])
                _assert_same_step(b, bobs, breward, bdone, binfo, res)
                outcomes.add(res.outcome)
                steps_taken[b] += 1
            else:
                assert breward[b] == 0.0 and not bdone[b] and binfo.outcome[b] == Outcome.RUNNING
                assert np.array_equal(bobs.robot[b], before.robot[b])
                assert np.array_equal(bobs.humans[b], before.humans[b])
            assert np.array_equal(batch.human_goal[b], singles[b].human_goals)
        if batch.done.all():
            break
    assert Outcome.COLLISION in outcomes
    assert (steps_taken > 1).sum() >= 4  # the comparison covered real episodes
    assert steps_taken.max() > longest


def test_batch_slots_reset_mid_run_equal_fresh_single_episodes():
    # What training and the benchmark do: a finished slot restarts on the next case id.
    B = 4
    rng = np.random.default_rng(9)
    batch = BatchCrowdSim(SIMPLE, B)
    next_case = 0
    singles = []
    for b in range(B):
        batch.reset_episode(b, "train", next_case)
        singles.append(CrowdSim(SIMPLE))
        singles[b].reset("train", next_case)
        next_case += 1
    resets = 0
    for _ in range(200):
        actions = _random_actions(rng, B)
        bobs, breward, bdone, binfo = batch.step(actions)
        for b in range(B):
            _assert_same_step(b, bobs, breward, bdone, binfo, singles[b].step(actions[b]))
            if bdone[b]:
                batch.reset_episode(b, "train", next_case)
                singles[b] = CrowdSim(SIMPLE)
                singles[b].reset("train", next_case)
                next_case += 1
                resets += 1
    assert resets >= 5


def test_batch_without_active_mask_steps_every_unfinished_episode():
    batch = BatchCrowdSim(SIMPLE, 3)
    batch.reset("test", [0, 1, 2])
    batch.step(np.zeros((3, 2)))
    np.testing.assert_array_equal(batch.steps, [1, 1, 1])
    batch.step(np.zeros((3, 2)), active=np.array([True, False, True]))
    np.testing.assert_array_equal(batch.steps, [2, 1, 2])
    with pytest.raises(ValueError):
        BatchCrowdSim(SIMPLE, 0)


# ------------------------------------------------------------------------- episodes from a given crowd
def test_reset_to_starts_from_the_given_crowd_like_a_case():
    sim = CrowdSim(SIMPLE)
    obs = sim.reset("test", 4)
    crowd = np.hstack([obs.humans[:, 0:2], sim.human_goals])
    again = sim.reset_to(crowd)
    np.testing.assert_array_equal(again.robot, obs.robot)
    np.testing.assert_array_equal(again.humans, obs.humans)
    np.testing.assert_array_equal(sim.human_goals, crowd[:, 2:4])
    assert sim.time == 0.0 and not sim.done
    # The same crowd steps the same way as the case (re-goals aside, which use their own stream).
    a = CrowdSim(SIMPLE)
    a.reset("test", 4)
    for steps in range(40):  # noqa: B007 (the count after the loop is the point)
        ra, rb = a.step((0.0, 0.6)), sim.step((0.0, 0.6))
        np.testing.assert_array_equal(ra.observation.humans, rb.observation.humans)
        assert (ra.reward, ra.outcome) == (rb.reward, rb.outcome)
        if ra.done:
            break
    assert steps > 5


def test_reset_to_takes_any_crowd_size_and_a_robot_start_and_goal():
    sim = CrowdSim(SIMPLE)
    obs = sim.reset_to(np.zeros((0, 4)), robot_start=(1.0, 2.0), robot_goal=(1.0, 3.0))
    assert obs.humans.shape == (0, 5)
    np.testing.assert_array_equal(obs.robot[[0, 1, 5, 6]], (1.0, 2.0, 1.0, 3.0))
    assert sim.step((0.0, 1.0)).outcome == Outcome.RUNNING
    assert sim.step((0.0, 1.0)).outcome == Outcome.RUNNING
    assert sim.step((0.0, 1.0)).outcome == Outcome.SUCCESS  # 0.25 m from the goal
    seven = np.column_stack([np.linspace(-3, 3, 7), np.full(7, 2.0), np.linspace(3, -3, 7), np.full(7, -2.0)])
    assert sim.reset_to(seven).humans.shape == (7, 5)
    sim.step((0.0, 0.0))
    assert sim.reset("test", 0).humans.shape == (5, 5)  # a case again: the scenario's crowd size


@pytest.mark.parametrize("humans, message", [
    (np.zeros((3, 3)), r"shape \(3, 4\)"),
    ([[0.0, 1.0, "x", 2.0]], "numbers"),
    ([[0.0, math.nan, 1.0, 1.0]], "NaN or inf"),
    (None, "must be an"),
    (np.zeros(4), r"shape \(4, 4\)"),
])
def test_reset_to_refuses_bad_crowds_with_a_message(humans, message):
    sim = CrowdSim(SIMPLE)
    with pytest.raises(ValueError, match=message):
        sim.reset_to(humans)


def test_reset_to_refuses_a_bad_robot_start_and_bad_goals():
    sim = CrowdSim(SIMPLE)
    crowd = [[0.0, 1.0, 0.0, -1.0]]
    with pytest.raises(ValueError, match="robot_start"):
        sim.reset_to(crowd, robot_start=(0.0, math.inf))
    with pytest.raises(ValueError, match="robot_goal"):
        sim.reset_to(crowd, robot_goal=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="seed"):
        sim.reset_to(crowd, seed=-1)
    with pytest.raises(RuntimeError, match="reset"):
        sim.set_human_goals([[0.0, 0.0]])  # no episode yet
    sim.reset_to(crowd)
    with pytest.raises(ValueError, match=r"goals must have shape \(1, 2\)"):
        sim.set_human_goals([[0.0, 0.0], [1.0, 1.0]])


@pytest.mark.parametrize("resets_velocity", [True, False])
def test_a_changed_goal_is_a_new_goal_with_the_velocity_reset(resets_velocity):
    cfg = SimConfig.for_scenario("simple", circle_humans=2, regoal_resets_velocity=resets_velocity)
    sim = CrowdSim(cfg)
    sim.reset_to([[-3.0, -3.0, 3.0, -3.0], [-3.0, 3.0, 3.0, 3.0]], robot_start=(20.0, 20.0), robot_goal=(20.0, 40.0))
    for _ in range(3):
        res = sim.step((0.0, 0.0))
    assert (np.hypot(*res.observation.humans[:, 2:4].T) > 0.9).all()  # both walking
    changed = sim.set_human_goals([[-5.0, -3.0], [3.0, 3.0]])  # human 0 turns round, human 1 keeps its goal
    np.testing.assert_array_equal(changed, [True, False])
    obs = sim.observe()
    np.testing.assert_array_equal(obs.humans[0, 2:4], 0.0 if resets_velocity else res.observation.humans[0, 2:4])
    np.testing.assert_array_equal(obs.humans[1, 2:4], res.observation.humans[1, 2:4])
    assert [len(tp) for tp in sim.turning_points] == [2, 1]
    np.testing.assert_array_equal(sim.turning_points[0][1], obs.humans[0, 0:2])
    sim.set_human_goals([[-6.0, -3.0], [3.0, 3.0]])  # changed again before moving: the same turn
    assert [len(tp) for tp in sim.turning_points] == [2, 1]
    res = sim.step((0.0, 0.0))
    assert res.observation.humans[0, 2] < 0  # walking to its new goal
    assert not res.regoaled.any()


def test_batch_reset_to_checks_the_crowd_shape():
    batch = BatchCrowdSim(SIMPLE, 2)
    with pytest.raises(ValueError, match=r"shape \(2, 5, 4\)"):
        batch.reset_to(np.zeros((3, 5, 4)))
    with pytest.raises(ValueError, match=r"humans must have shape \(5, 4\)"):
        batch.reset_to(np.zeros((2, 4, 4)))
    with pytest.raises(ValueError, match="2 seeds"):
        batch.reset_to(np.zeros((2, 5, 4)), seeds=[1])
    small = BatchCrowdSim(SIMPLE, 2, human_num=3)
    with pytest.raises(ValueError, match="3 humans per episode"):
        small.reset("test", [0, 1])


def test_a_unicycle_robot_turns_at_most_its_constraint_and_drives_along_its_heading():
    cfg = SimConfig.for_scenario("simple", robot_kinematics="unicycle", rotation_constraint=math.pi / 4)
    sim = CrowdSim(cfg)
    obs = sim.reset("test", 0)
    assert obs.robot[8] == cfg.robot_theta
    # A command straight to the right (a turn of -pi/2): the robot turns by -pi/4 only, at the commanded speed.
    res = sim.step([0.8, 0.0])
    assert res.observation.robot[8] == pytest.approx(math.pi / 4)
    robot = res.observation.robot
    np.testing.assert_allclose(robot[2:4], 0.8 * np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)]))
    np.testing.assert_allclose(robot[0:2], np.array(cfg.robot_start) + robot[2:4] * cfg.time_step)
    # A stop keeps the heading; a command within the constraint is followed exactly.
    assert sim.step([0.0, 0.0]).observation.robot[8] == pytest.approx(math.pi / 4)
    within = 0.5 * np.array([math.cos(math.pi / 3), math.sin(math.pi / 3)])
    res = sim.step(within)
    np.testing.assert_allclose(res.observation.robot[2:4], within)
    assert res.observation.robot[8] == pytest.approx(math.pi / 3)
    # A holonomic robot takes the same command at once and keeps its heading.
    holo = CrowdSim(SimConfig.for_scenario("simple"))
    holo.reset("test", 0)
    res = holo.step([0.8, 0.0])
    np.testing.assert_allclose(res.observation.robot[2:4], [0.8, 0.0])
    assert res.observation.robot[8] == SimConfig().robot_theta


def test_every_unicycle_action_is_followed_exactly():
    from crowd_sim_node.frames import sim_action_table
    from crowd_sim_node.kinematics import RobotKinematics

    for constraint in (math.pi, math.pi / 4):
        cfg = SimConfig.for_scenario("simple", robot_kinematics="unicycle", rotation_constraint=constraint)
        table, kinematics = sim_action_table(cfg), RobotKinematics.of(cfg)
        turns = np.linspace(-constraint, constraint, 16)
        for index in range(1, 81):
            sim = CrowdSim(cfg)
            obs = sim.reset("test", 0)
            wanted = kinematics.action_velocities(table[index], obs.robot)
            res = sim.step(wanted)
            np.testing.assert_allclose(res.observation.robot[2:4], wanted, atol=1e-12)
            turn, want = res.observation.robot[8] - obs.robot[8], turns[(index - 1) // 5]
            assert (math.cos(turn), math.sin(turn)) == pytest.approx((math.cos(want), math.sin(want)), abs=1e-9)


def test_unicycle_settings_are_checked():
    with pytest.raises(ValueError, match="robot_kinematics must be one of"):
        SimConfig(robot_kinematics="diff")
    with pytest.raises(ValueError, match="rotation_constraint must be in"):
        SimConfig(robot_kinematics="unicycle", rotation_constraint=4.0)
