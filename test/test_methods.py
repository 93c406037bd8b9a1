"""The policy contract, run over every method of the registry (ORCA included): a method is one module with a
``make_policy`` (and a ``Learner`` if it learns); its policy takes any crowd and answers a world-frame velocity, a
crowd padded to its traced size decides as the unpadded crowd, a rotated and shifted scene gives the rotated command,
a checkpoint decides as the learner that wrote it, and another method's checkpoint is refused with one line."""
import math

import numpy as np
import pytest
import torch

from crowd_sim_node import SimConfig
from sg_dqn_nav.common.policy import Policy
from sg_dqn_nav.common.registry import LEARNED_POLICIES, METHODS
from sg_dqn_nav.methods import make_learner, make_policy, method_module
from sg_dqn_nav.training.train import policy_train_config

from scenes import random_world_state

torch.set_num_threads(1)
SIM = SimConfig.for_scenario("simple")


def learner_of(name: str, seed: int):
    return make_learner(name, policy_train_config(name, "simple", seed=seed), SIM, [seed])


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, str]:
    """One random-but-trained-format checkpoint per learned method, written by its learner as training does."""
    out = tmp_path_factory.mktemp("contract")
    return {name: str(learner_of(name, 3).save_seed_checkpoint(0, out / f"{name}.pt", SIM, {"policy": name}))
            for name in LEARNED_POLICIES}


def build(name: str, checkpoints: dict[str, str]):
    return make_policy(name, SIM, checkpoints.get(name))


@pytest.mark.parametrize("name", METHODS)
def test_a_method_is_one_module_with_its_policy_and_learner(name):
    module = method_module(name)
    assert callable(module.make_policy)
    assert hasattr(module, "Learner") == METHODS[name].learned
    if METHODS[name].learned:
        assert module.Learner.name == name


@pytest.mark.parametrize("name", METHODS)
def test_predict_takes_any_crowd_and_answers_a_world_velocity(name, checkpoints):
    policy = build(name, checkpoints)
    assert isinstance(policy, Policy) and policy.name == name
    if METHODS[name].planning_depth is not None:
        assert policy.planner.cfg.depth == METHODS[name].planning_depth
    rng = np.random.default_rng(5)
    for n in (0, 1, 3, 7, 12, 60):  # 60: beyond the largest traced crowd size
        robot, humans = random_world_state(rng, n)
        policy.reset()
        velocity = policy.predict(robot, humans)
        assert velocity.shape == (2,) and np.isfinite(velocity).all()
        assert np.linalg.norm(velocity) <= robot[7] + 1e-6


@pytest.mark.parametrize("name", LEARNED_POLICIES)
def test_a_crowd_padded_to_its_traced_size_decides_as_the_crowd_itself(name, checkpoints):
    policy = build(name, checkpoints)
    rng = np.random.default_rng(6)
    for n in (1, 3, 7, 12):  # traced as 5, 5, 10, 20 humans with the rest masked
        robot, humans = random_world_state(rng, n)
        policy.reset()
        policy.predict(robot, humans)
        rg, hg, mask = policy.planning_frame_batch(robot, humans)
        assert policy.last_action == int(policy.batch_decision.plan(rg, hg, mask)[0])


def _rotation(angle: float) -> np.ndarray:
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


@pytest.mark.parametrize("name", METHODS)
def test_a_rotated_and_shifted_scene_gives_the_rotated_command(name, checkpoints):
    policy = build(name, checkpoints)
    rng = np.random.default_rng(7)
    for _ in range(4):
        robot, humans = random_world_state(rng, 5)
        rot, shift = _rotation(rng.uniform(-math.pi, math.pi)), rng.uniform(-5, 5, 2)
        moved_robot, moved_humans = robot.copy(), humans.copy()
        moved_robot[0:2], moved_robot[2:4] = rot @ robot[0:2] + shift, rot @ robot[2:4]
        moved_robot[5:7] = rot @ robot[5:7] + shift
        moved_humans[:, 0:2], moved_humans[:, 2:4] = humans[:, 0:2] @ rot.T + shift, humans[:, 2:4] @ rot.T
        policy.reset()
        command = policy.predict(robot, humans)
        policy.reset()
        np.testing.assert_allclose(policy.predict(moved_robot, moved_humans), rot @ command, atol=1e-5)


@pytest.mark.parametrize("name", LEARNED_POLICIES)
def test_a_checkpoint_decides_as_the_learner_that_wrote_it(name, tmp_path):
    learner = learner_of(name, 4)
    policy = make_policy(name, SIM, learner.save_seed_checkpoint(0, tmp_path / "m.pt", SIM, {"policy": name}))
    rng = np.random.default_rng(8)
    for n in (2, 5, 10):
        robot, humans = random_world_state(rng, n)
        policy.reset()
        policy.predict(robot, humans)
        rg, hg, _ = policy.planning_frame_batch(robot, humans)
        assert int(learner.greedy(rg[None], hg[None])[0, 0]) == policy.last_action


@pytest.mark.parametrize("name", METHODS)
def test_another_methods_checkpoint_is_refused_with_one_line(name, checkpoints):
    for other in (o for o in LEARNED_POLICIES if o != name):
        with pytest.raises(ValueError, match=f"trained as '{other}'|takes no --model") as refused:
            make_policy(name, SIM, checkpoints[other])
        assert "\n" not in str(refused.value)
