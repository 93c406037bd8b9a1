"""The Gymnasium environment ``sg_dqn_nav/CrowdNav-v0`` over our simulator."""
import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sg_dqn_nav.gym  # noqa: F401  (registers the environment)
from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim
from crowd_sim_node.frames import to_goal_frame
from sg_dqn_nav.evaluate import run_episode
from sg_dqn_nav.methods import make_policy

SIMPLE = SimConfig.for_scenario("simple")
# positions are unbounded: the infinite Box bounds are intended (the checker only warns)
pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value")


@pytest.mark.parametrize("kwargs", [{}, {"action_type": "velocity"}, {"frame": "goal", "scenario": "complex"}])
def test_the_environment_passes_gymnasiums_checker(kwargs):
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0", **kwargs).unwrapped
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    n = 10 if kwargs.get("scenario") == "complex" else 5
    assert obs["robot"].shape == (9,) and obs["humans"].shape == (n, 5)


@pytest.mark.parametrize("policy_name", ["orca", "sg_dqn"])
def test_a_test_case_through_the_env_is_evaluates_episode(policy_name):
    """Case 17 of the test cases, driven by the same policy: the same trajectory, outcome and return."""
    policy = make_policy(policy_name, SIMPLE)
    trajectory = []
    record = run_episode(CrowdSim(SIMPLE), policy, "test", 17, trajectory)
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0", scenario="simple", action_type="velocity")
    obs, info = env.reset(options={"phase": "test", "case": 17})
    assert info == {"phase": "test", "case": 17}
    policy.reset()
    rewards, k = [], 0
    np.testing.assert_array_equal(obs["robot"], trajectory[0][0])
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs["robot"], obs["humans"]))
        k += 1
        rewards.append(reward)
        np.testing.assert_array_equal(obs["robot"], trajectory[k][0])
        np.testing.assert_array_equal(obs["humans"], trajectory[k][1])
        if terminated or truncated:
            break
    assert rewards == record.rewards and info["outcome"] == record.outcome and info["time"] == record.time
    assert truncated == (record.outcome == "timeout")


@pytest.mark.parametrize("input_frame", ["goal", "reference"])
def test_discrete_actions_are_the_learned_policies_action_table(input_frame, tmp_path):
    """A model's chosen index through the discrete env (``action_frame`` = the model's input frame) is its command
    through the velocity env: the same step."""
    if input_frame == "goal":
        policy = make_policy("sg_dqn", SIMPLE)
    else:
        from sg_dqn_nav.methods import make_learner
        from sg_dqn_nav.training.config import TrainConfig

        model = make_learner("sg_dqn", TrainConfig(input_frame="reference"), SIMPLE, [3]).save_seed_checkpoint(
            0, tmp_path / "reference.pt", SIMPLE, {})
        policy = make_policy("sg_dqn", SIMPLE, model=model)
    a = gymnasium.make("sg_dqn_nav/CrowdNav-v0", scenario="simple", action_frame=input_frame)
    b = gymnasium.make("sg_dqn_nav/CrowdNav-v0", scenario="simple", action_type="velocity")
    oa, _ = a.reset(options={"phase": "val", "case": 3})
    ob, _ = b.reset(options={"phase": "val", "case": 3})
    for _ in range(20):
        velocity = policy.predict(oa["robot"], oa["humans"])
        oa, ra, ta, _, _ = a.step(policy.last_action)   # the index ...
        ob, rb, tb, _, _ = b.step(velocity)             # ... and its velocity: the same step
        np.testing.assert_array_equal(oa["humans"], ob["humans"])
        assert ra == rb
        if ta:
            break


def test_seeding_reproduces_and_draws_training_cases():
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0")
    first, info1 = env.reset(seed=42)
    again, info2 = env.reset(seed=42)
    other, info3 = env.reset(seed=43)
    assert info1 == info2 and info1["phase"] == "train" and info1 != info3
    np.testing.assert_array_equal(first["humans"], again["humans"])
    assert not np.array_equal(first["humans"], other["humans"])
    with pytest.raises(ValueError, match="needs a 'case'"):
        env.reset(options={"phase": "test"})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"cases": 3})


def test_goal_frame_observations():
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0", frame="goal")
    world = gymnasium.make("sg_dqn_nav/CrowdNav-v0")
    obs, _ = env.reset(options={"case": 5})
    wobs, _ = world.reset(options={"case": 5})
    robot, humans = to_goal_frame(wobs["robot"], wobs["humans"])
    np.testing.assert_allclose(obs["robot"], robot)
    np.testing.assert_allclose(obs["humans"], humans)
    assert obs["robot"][0] == 0 and obs["robot"][1] == 0 and math.isclose(obs["robot"][5], 8.0)


def test_bad_actions_and_steps_are_refused_with_a_message():
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (81, -1, 2.5, [1, 2]):
        with pytest.raises(ValueError, match="integer in"):
            env.step(bad)
    velocity_env = gymnasium.make("sg_dqn_nav/CrowdNav-v0", action_type="velocity").unwrapped
    velocity_env.reset(seed=0)
    with pytest.raises(ValueError, match="finite world-frame velocity"):
        velocity_env.step([np.nan, 0.0])
    with pytest.raises(ValueError, match="frame"):
        gymnasium.make("sg_dqn_nav/CrowdNav-v0", frame="robot")


def test_rgb_array_rendering_draws_the_scene():
    env = gymnasium.make("sg_dqn_nav/CrowdNav-v0", render_mode="rgb_array")
    env.reset(options={"case": 2})
    for _ in range(5):
        env.step(0)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.shape[0] >= 300
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10  # not blank: robot, humans, goal, trails


def test_the_vector_env_equals_n_single_envs_with_autoreset():
    n, seed = 4, 11
    vec = gymnasium.make_vec("sg_dqn_nav/CrowdNav-v0", num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gymnasium.make("sg_dqn_nav/CrowdNav-v0") for _ in range(n)]
    vobs, vinfo = vec.reset(seed=seed)
    first = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    assert [int(c) for c in vinfo["case"]] == [env.unwrapped._case for env in singles]
    for i, obs in enumerate(first):
        np.testing.assert_array_equal(vobs["humans"][i], obs["humans"])
    rng = np.random.default_rng(0)
    ended = [False] * n
    episodes_ended = 0
    for _ in range(150):
        actions = rng.integers(0, 81, n)
        vobs, vrew, vterm, vtrunc, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:  # next-step autoreset: the single env is reset by hand, from its own stream
                obs, _ = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                obs, reward, term, trunc, _ = env.step(int(actions[i]))
            np.testing.assert_array_equal(vobs["humans"][i], obs["humans"])
            np.testing.assert_array_equal(vobs["robot"][i], obs["robot"])
            assert (vrew[i], bool(vterm[i]), bool(vtrunc[i])) == (reward, term, trunc)
            ended[i] = term or trunc
            episodes_ended += ended[i]
    assert episodes_ended >= 4  # the comparison went through autoresets
    assert vec.observation_space.contains(vobs)
