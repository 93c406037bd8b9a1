"""``input_frame``: the goal-aligned frame (default) and the reference code's inputs, for every learned method."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim
from crowd_sim_node.frames import action_table, to_goal_frame, translated_no_rotation
from crowd_sim_node.reward import compute_reward
from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel, ModelConfig
from sg_dqn_nav.common.settings import PlannerConfig
from sg_dqn_nav.methods.sg_dqn.planner import RolloutPlanner
from sg_dqn_nav.methods import make_policy
from sg_dqn_nav.common.checkpoint import read_checkpoint
from sg_dqn_nav.training.train import ReplayMemory, train
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.methods.mp_rgl import translated_inputs

torch.set_num_threads(1)
SIM = SimConfig.for_scenario("simple")


def world_state(rng: np.random.Generator, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    robot = np.array([rng.uniform(-2, 2), rng.uniform(-4, 0), rng.uniform(-1, 1), rng.uniform(-1, 1), 0.3,
                      rng.uniform(-2, 2), rng.uniform(2, 4), 1.0, math.pi / 2])
    humans = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-4, 4, n), rng.uniform(-1, 1, n),
                              rng.uniform(-1, 1, n), np.full(n, 0.3)])
    return robot, humans


def test_translated_no_rotation_is_the_reference_codes_input():
    """From a world state: robot [theta, theta, vx, vy, r, d_goal, atan2(gy - py, gx - px), v_pref, theta], humans
    translated, world axes; the same as the goal-frame route (``translated_inputs``) for theta = pi/2."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        robot, humans = world_state(rng)
        rt, ht = translated_no_rotation(robot, humans)
        np.testing.assert_allclose(rt, [math.pi / 2, math.pi / 2, robot[2], robot[3], 0.3,
                                        math.hypot(robot[5] - robot[0], robot[6] - robot[1]),
                                        math.atan2(robot[6] - robot[1], robot[5] - robot[0]), 1.0, math.pi / 2])
        np.testing.assert_allclose(ht[:, :2], humans[:, :2] - robot[:2])
        np.testing.assert_allclose(ht[:, 2:], humans[:, 2:])
        rg, hg = to_goal_frame(torch.tensor(robot), torch.tensor(humans))
        r2, h2 = translated_inputs(rg, hg)
        np.testing.assert_allclose(r2.numpy(), rt, atol=1e-12)
        np.testing.assert_allclose(h2.numpy(), ht, atol=1e-12)


def test_a_reference_q_network_is_the_goal_network_on_the_reference_input():
    """input_frame='reference': Q(world state) = the same weights fed trans_no_rotation(world state); the
    environment model takes the world state raw (its prediction is in world coordinates)."""
    torch.manual_seed(0)
    ref, plain = DuelingQNetwork(ModelConfig(input_frame="reference")), DuelingQNetwork()
    plain.load_state_dict(ref.state_dict())
    rng = np.random.default_rng(4)
    robot, humans = (torch.tensor(x, dtype=torch.float32)[None] for x in world_state(rng))
    mask = torch.ones(1, 5, dtype=torch.bool)
    torch.testing.assert_close(ref(robot, humans, mask), plain(*translated_no_rotation(robot, humans), mask))
    # world axes: a rotated scene gives another Q (the goal frame's Q would be the same)
    c, s = math.cos(0.7), math.sin(0.7)
    rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float32)
    r2, h2 = robot.clone(), humans.clone()
    for a, b in ((0, 2), (2, 4), (5, 7)):
        r2[..., a:b] = r2[..., a:b] @ rot.T
    for a, b in ((0, 2), (2, 4)):
        h2[..., a:b] = h2[..., a:b] @ rot.T
    assert not torch.allclose(ref(robot, humans, mask), ref(r2, h2, mask), atol=1e-4)


def test_the_reference_planner_moves_the_robot_by_world_fixed_actions():
    """Planning in the world frame: a candidate moves the robot from its world position by the world-fixed action,
    its reward is the simulator's reward function on world positions, and the successor is a world state."""
    torch.manual_seed(1)
    cfg = ModelConfig(input_frame="reference")
    q_net, env_model = DuelingQNetwork(cfg).eval(), EnvironmentModel(cfg).eval()
    actions = torch.as_tensor(action_table(), dtype=torch.float32)
    planner = RolloutPlanner(q_net, env_model, actions, SIM.reward, PlannerConfig(), input_frame="reference")
    rng = np.random.default_rng(5)
    robot, humans = (torch.tensor(x, dtype=torch.float32)[None] for x in world_state(rng))
    mask = torch.ones(1, 5, dtype=torch.bool)
    with torch.no_grad():
        q = q_net(robot, humans, mask)
        top_q, top_a, reward, done, r2, h2, _ = planner._expand(robot, humans, mask, q, 10)
        pred = env_model(robot, humans, mask)
    vel = actions[top_a[0]]
    torch.testing.assert_close(r2[:, 0:2], robot[:, 0:2] + vel * SIM.time_step)
    torch.testing.assert_close(r2[:, 2:4], vel)
    torch.testing.assert_close(r2[:, 4:], robot[:, 4:].expand(10, -1))
    torch.testing.assert_close(h2, pred.expand(10, -1, -1))
    start = robot[:, None, 0:2].expand(1, 10, 2)
    want = compute_reward(start, start + vel[None] * SIM.time_step, robot[:, None, 5:7].expand(1, 10, 2),
                          robot[:, None, 4], humans[:, None, :, 0:2].expand(1, 10, 5, 2),
                          pred[:, None, :, 0:2].expand(1, 10, 5, 2), humans[:, None, :, 4].expand(1, 10, 5), SIM.reward)
    torch.testing.assert_close(reward, want.reward)


def test_the_reference_replay_memory_keeps_world_states():
    rng = np.random.default_rng(6)
    robot, humans = world_state(rng)
    nrobot, nhumans = world_state(rng)
    memory = ReplayMemory(10, 5, input_frame="reference")
    memory.add(robot[None], humans[None], np.array([3]), np.array([0.1]), nrobot[None], nhumans[None], np.array([0.0]))
    np.testing.assert_allclose(memory.robot[0, 0].numpy(), robot, rtol=1e-6)
    np.testing.assert_allclose(memory.next_humans[0, 0].numpy(), nhumans, rtol=1e-6)
    np.testing.assert_allclose(memory.pred_target[0, 0].numpy(), nhumans, rtol=1e-6)


@pytest.mark.parametrize("policy", ["sg_dqn", "dueling_dqn", "lm_sarl", "mp_rgl"])
def test_a_reference_frame_model_trains_saves_its_frame_and_commands_world_fixed_actions(tmp_path, policy):
    """Every learned method trains in input_frame='reference'; the checkpoint says so (frame 'episode'), and the
    loaded policy's command is a row of the world-fixed action table, the one its eager planner chooses."""
    cfg = TrainConfig(policy=policy, input_frame="reference", episodes=2, val_interval=2, val_cases=2,
                      batch_size=20, updates_per_episode=2, parallel_envs=2,
                      planning_depth=0 if policy == "dueling_dqn" else 1)
    best = train(cfg, tmp_path / "run", progress=False)
    data, _ = read_checkpoint(best)
    assert data["frame"] == "episode" and data["action_space"]["frame"] == "episode"
    assert data["model_config"]["input_frame"] == "reference"
    policy_obj = make_policy(policy, SIM, model=best)
    assert policy_obj.input_frame == "reference"
    sim = CrowdSim(SIM)
    obs = sim.reset("test", 4)
    table = action_table()
    decide = policy_obj.lookahead if hasattr(policy_obj, "lookahead") else policy_obj.planner
    for _ in range(6):
        v = policy_obj.predict(obs.robot, obs.humans)
        np.testing.assert_allclose(v, table[policy_obj.last_action], atol=1e-6)
        robot, humans = (torch.tensor(x, dtype=torch.float32)[None] for x in (obs.robot, obs.humans))
        assert int(decide.plan(robot, humans, torch.ones(1, 5, dtype=torch.bool))) == policy_obj.last_action
        obs = sim.step(v).observation


def _rigid(robot: np.ndarray, humans: np.ndarray, phi: float, shift: np.ndarray):
    """The scene turned by ``phi`` about the origin and shifted: positions, velocities, goal and heading."""
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    r, h = robot.copy(), humans.copy()
    r[0:2], r[2:4], r[5:7] = rot @ robot[0:2] + shift, rot @ robot[2:4], rot @ robot[5:7] + shift
    r[8] = robot[8] + phi
    h[:, 0:2] = humans[:, 0:2] @ rot.T + shift
    h[:, 2:4] = humans[:, 2:4] @ rot.T
    return r, h, rot


def _policy(policy: str, input_frame: str, tmp_path):
    if policy == "orca":
        return make_policy("orca", SIM)
    from sg_dqn_nav.methods import make_learner

    cfg = TrainConfig(policy=policy, input_frame=input_frame, planning_depth=0 if policy == "dueling_dqn" else 1)
    path = make_learner(policy, cfg, SIM, [11]).save_seed_checkpoint(0, tmp_path / f"{policy}.pt", SIM,
                                                                     {"policy": policy})
    return make_policy(policy, SIM, model=path)


@pytest.mark.parametrize("policy,input_frame", [(p, f) for p in ("sg_dqn", "dueling_dqn", "lm_sarl", "mp_rgl")
                                                for f in ("goal", "reference")] + [("mp_rgl", "translated"),
                                                                                   ("orca", "goal")])
def test_a_rotated_and_shifted_scene_gives_the_rotated_commands(policy, input_frame, tmp_path):
    """The episode frame: an episode driven in the benchmark, then replayed turned and shifted by random rigid
    motions (a new goal in another direction and place), gives the same decisions, turned (every learned method in
    every input frame, and ORCA); in the benchmark the episode frame is the identity."""
    agent = _policy(policy, input_frame, tmp_path)
    sim = CrowdSim(SIM)
    obs = sim.reset("test", 7)
    agent.reset()
    states, commands, chosen = [], [], []
    for _ in range(10):
        states.append((obs.robot.copy(), obs.humans.copy()))
        commands.append(agent.predict(obs.robot, obs.humans))
        chosen.append(getattr(agent, "last_action", None))
        assert agent.episode_frame.frame.identity
        res = sim.step(commands[-1])
        obs = res.observation
        if res.done:
            break
    rng = np.random.default_rng(8)
    for _ in range(4):
        phi, shift = rng.uniform(-math.pi, math.pi), rng.uniform(-20, 20, 2)
        agent.reset()
        for (robot, humans), v, a in zip(states, commands, chosen):
            r, h, rot = _rigid(robot, humans, phi, shift)
            got = agent.predict(r, h)
            assert getattr(agent, "last_action", None) == a
            np.testing.assert_allclose(got, rot @ v, atol=1e-6)


def test_the_episode_frame_is_the_identity_in_the_benchmark_and_follows_a_new_goal():
    from crowd_sim_node.frames import EpisodeFrame
    from sg_dqn_nav.common.policy import EpisodeFrameTracker

    robot, humans = world_state(np.random.default_rng(9))
    frame = EpisodeFrame((0.0, -4.0), (0.0, 4.0))
    r, h = frame.to_episode(robot, humans)
    assert frame.identity and r is robot and h is humans
    v = robot[2:4]
    assert frame.velocity_to_world(v) is v
    # a goal 5 m east of a robot at (10, 10): the episode frame puts the robot at (0, -2.5), the goal at (0, 2.5)
    tracker = EpisodeFrameTracker()
    start = np.array([10.0, 10.0, 0, 0, 0.3, 15.0, 10.0, 1.0, 0.0])
    r, _ = tracker.to_episode(start, humans)
    np.testing.assert_allclose(r[[0, 1, 5, 6, 8]], [0, -2.5, 0, 2.5, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(tracker.velocity_to_world(np.array([0.0, 1.0])), [1.0, 0.0], atol=1e-12)
    moved = start.copy()
    moved[0] = 12.0  # the same goal: the frame stays (the robot's progress shows)
    np.testing.assert_allclose(tracker.to_episode(moved, humans)[0][:2], [0, -0.5], atol=1e-12)
    moved[5:7] = (12.0, 0.0)  # a new goal: a new frame from the robot's position now
    np.testing.assert_allclose(tracker.to_episode(moved, humans)[0][[0, 1, 5, 6]], [0, -5, 0, 5], atol=1e-12)


@pytest.mark.parametrize("input_frame", ["goal", "reference"])
def test_evaluate_on_moved_scenes_gives_the_benchmarks_episodes(input_frame, tmp_path):
    """``evaluate --moved-scenes``: every episode turned and shifted by its own random rigid motion; a policy in the
    episode frame drives the same episodes (outcome and time per case)."""
    from sg_dqn_nav.evaluate import MovedScenes, evaluate

    agent = _policy("sg_dqn", input_frame, tmp_path)
    _, plain = evaluate(agent, SIM, cases=4, progress=False)
    _, moved = evaluate(agent, SIM, cases=4, progress=False, moved_scenes=5)
    assert [(r.outcome, r.time) for r in moved] == [(r.outcome, r.time) for r in plain]
    wrapped = MovedScenes(agent, 5)
    first = (wrapped.angle, *wrapped.shift)
    wrapped.reset()
    assert (wrapped.angle, *wrapped.shift) != first  # a new rigid motion per episode
