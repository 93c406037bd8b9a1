"""A unicycle robot on the learned side: every learned method trains, saves, loads and decides for it; its commands
are ones the robot follows exactly; the planners' successors move it as the simulator does; a model is refused by a
simulator of the other kinematics with one line."""
import math

import numpy as np
import pytest
import torch

from crowd_sim_node import CrowdSim, SimConfig
from crowd_sim_node.frames import sim_action_table
from crowd_sim_node.kinematics import RobotKinematics
from sg_dqn_nav.common.registry import LEARNED_POLICIES
from sg_dqn_nav.common.successors import candidate_steps
from sg_dqn_nav.methods import make_learner, make_policy
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.training.train import policy_train_config, train

torch.set_num_threads(1)
TURN = math.pi / 4
UNICYCLE = SimConfig.for_scenario("simple", robot_kinematics="unicycle", rotation_constraint=TURN)
HOLONOMIC = SimConfig.for_scenario("simple")


def unicycle_train_config(name: str, seed: int = 3) -> TrainConfig:
    return policy_train_config(name, "simple", seed=seed,
                               overrides={"robot_kinematics": "unicycle", "rotation_constraint": TURN})


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("unicycle")
    paths = {}
    for name in LEARNED_POLICIES:
        learner = make_learner(name, unicycle_train_config(name), UNICYCLE, [3])
        paths[name] = str(learner.save_seed_checkpoint(0, out / f"{name}.pt", UNICYCLE, {"policy": name}))
    return paths


@pytest.mark.parametrize("name", LEARNED_POLICIES)
def test_a_unicycle_model_commands_what_the_robot_follows_exactly(name, checkpoints):
    policy = make_policy(name, UNICYCLE, checkpoints[name])
    assert policy.checkpoint.model_config.use_heading  # its actions are relative to the heading it must see
    sim = CrowdSim(UNICYCLE)
    obs = sim.reset("test", 4)
    policy.reset()
    for _ in range(20):
        command = policy.predict(obs.robot, obs.humans)
        res = sim.step(command)
        np.testing.assert_allclose(res.observation.robot[2:4], command, atol=1e-9)
        turn = math.remainder(res.observation.robot[8] - obs.robot[8], 2 * math.pi)
        assert abs(turn) <= TURN + 1e-9
        if res.done:
            break
        obs = res.observation


@pytest.mark.parametrize("name", LEARNED_POLICIES)
def test_a_model_is_refused_by_a_simulator_of_the_other_kinematics(name, checkpoints, tmp_path):
    with pytest.raises(ValueError, match="unicycle .* robot, not this holonomic one") as refused:
        make_policy(name, HOLONOMIC, checkpoints[name])
    assert "\n" not in str(refused.value)
    looser = SimConfig.for_scenario("simple", robot_kinematics="unicycle", rotation_constraint=math.pi)
    with pytest.raises(ValueError, match="not this unicycle"):
        make_policy(name, looser, checkpoints[name])
    holonomic = make_learner(name, policy_train_config(name, "simple", seed=3), HOLONOMIC, [3])
    path = holonomic.save_seed_checkpoint(0, tmp_path / "h.pt", HOLONOMIC, {"policy": name})
    with pytest.raises(ValueError, match="holonomic robot, not this unicycle"):
        make_policy(name, UNICYCLE, path)


def test_the_planners_successors_move_the_robot_as_the_simulator_does():
    table = torch.as_tensor(sim_action_table(UNICYCLE))
    kinematics = RobotKinematics.of(UNICYCLE)
    sim = CrowdSim(UNICYCLE)
    obs = sim.reset("test", 2)
    for _ in range(3):  # turn the robot away from its start heading first
        obs = sim.step(kinematics.action_velocities(sim_action_table(UNICYCLE)[3], obs.robot)).observation
    robot = torch.as_tensor(obs.robot)[None]
    humans = torch.as_tensor(obs.humans)[None]
    mask = torch.ones(1, humans.shape[1], dtype=torch.bool)
    velocities = kinematics.action_velocities(table[None], robot[:, None, :])
    _, next_robot, _, _ = candidate_steps(robot, humans, mask, humans, velocities, UNICYCLE.reward,
                                          UNICYCLE.time_step, "reference", kinematics)
    for index in (1, 7, 40, 64, 80):
        step = CrowdSim(UNICYCLE)
        step.reset("test", 2)
        for _ in range(3):
            step.step(kinematics.action_velocities(sim_action_table(UNICYCLE)[3], step.observe().robot))
        after = step.step(velocities[0, index].numpy()).observation.robot
        np.testing.assert_allclose(next_robot[index, [0, 1, 2, 3]].numpy(), after[[0, 1, 2, 3]], atol=1e-9)
        assert math.cos(next_robot[index, 8] - after[8]) == pytest.approx(1.0)


def test_a_unicycle_run_trains_and_its_checkpoint_names_the_robot(tmp_path):
    cfg = TrainConfig(**{**unicycle_train_config("sg_dqn").to_dict(), "episodes": 2, "val_interval": 2,
                         "val_cases": 2, "batch_size": 8})
    best = train(cfg, tmp_path / "run", progress=False)
    data = torch.load(best, map_location="cpu", weights_only=False)
    assert data["action_space"]["kinematics"] == "unicycle" and data["action_space"]["frame"] == "heading"
    assert data["sim_config"]["robot_kinematics"] == "unicycle" and data["model_config"]["use_heading"]
    assert make_policy("sg_dqn", UNICYCLE, best).kinematics == RobotKinematics("unicycle", TURN)


@pytest.mark.parametrize("name", LEARNED_POLICIES)
def test_a_rotated_and_shifted_unicycle_scene_gives_the_rotated_command(name, checkpoints):
    policy = make_policy(name, UNICYCLE, checkpoints[name])
    rng = np.random.default_rng(9)
    sim = CrowdSim(UNICYCLE)
    for case in range(3):
        obs = sim.reset("test", case)
        robot, humans = obs.robot.copy(), obs.humans.copy()
        robot[8] = rng.uniform(-math.pi, math.pi)  # any heading
        angle, shift = rng.uniform(-math.pi, math.pi), rng.uniform(-5, 5, 2)
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        moved_robot, moved_humans = robot.copy(), humans.copy()
        moved_robot[0:2], moved_robot[2:4], moved_robot[5:7] = rot @ robot[0:2] + shift, rot @ robot[2:4], \
            rot @ robot[5:7] + shift
        moved_robot[8] = robot[8] + angle
        moved_humans[:, 0:2], moved_humans[:, 2:4] = humans[:, 0:2] @ rot.T + shift, humans[:, 2:4] @ rot.T
        policy.reset()
        command = policy.predict(robot, humans)
        policy.reset()
        np.testing.assert_allclose(policy.predict(moved_robot, moved_humans), rot @ command, atol=1e-5)
