"""Counterfactual transitions (issue 41): from a stored transition, every other action's transition is exactly what
the simulator gives when it is put back into the stored state and stepped with that action."""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import BatchCrowdSim, Outcome
from crowd_sim_node.frames import N_ACTIONS, actions_to_world, sim_action_table, to_planning_frame
from crowd_sim_node.kinematics import RobotKinematics
from sg_dqn_nav.common.counterfactual import choose_actions, counterfactual_batch
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.training.train import ReplayMemory, train_seeds

torch.set_num_threads(1)

# What a BatchCrowdSim episode's next step depends on (ORCA is stateless between steps: RVO2 gets every
# position and velocity anew; the generator draws the non-stop humans' new goals).
_EPISODE_STATE = ("robot_pos", "robot_vel", "robot_theta", "robot_goal", "human_pos", "human_vel", "human_goal",
                  "human_radius", "reach_count", "steps", "done", "_turned")


def _branches(sim: BatchCrowdSim, b: int, k: int) -> BatchCrowdSim:
    """A simulator of ``k`` episodes, each in the state episode ``b`` of ``sim`` is in now."""
    out = BatchCrowdSim(sim.cfg, k)
    for name in _EPISODE_STATE:
        getattr(out, name)[:] = getattr(sim, name)[b]
    out._rngs = [copy.deepcopy(sim._rngs[b]) for _ in range(k)]
    return out


def _stored_and_branched(cfg: SimConfig, frame: str, episodes: int, every: int):
    """Drive ``episodes`` training cases with a noisy goal-seeking robot; every ``every`` steps, put the stored
    transition into a replay memory and step 81 branches of the simulator from the same state, one per action.
    Returns (memory, per stored state: (next world robot (81, 9), next world humans (81, N, 5), reward (81,),
    outcome (81,)))."""
    kin = RobotKinematics.of(cfg)
    table = sim_action_table(cfg)
    rng = np.random.default_rng(0)
    sim = BatchCrowdSim(cfg, episodes)
    for b in range(episodes):
        sim.reset_episode(b, "train", b)
        if b % 2:  # the same crowd with the robot starting 2 m short of its goal (it rarely gets there otherwise)
            crowd = np.concatenate([sim.human_pos[b], sim.human_goal[b]], axis=1)
            sim.reset_episode_to(b, crowd, seed=b, robot_start=np.asarray(cfg.robot_goal) - (rng.uniform(-1, 1), 2.0))
    memory = ReplayMemory(4096, cfg.human_num, 1, N_ACTIONS, frame)
    branched = []
    while not sim.done.all():
        obs = sim.observe()
        live = ~sim.done
        to_goal = obs.robot[:, 5:7] - obs.robot[:, 0:2]
        velocity = to_goal / np.maximum(np.linalg.norm(to_goal, axis=-1, keepdims=True), 1e-9)
        # noisy, more so in every other episode: some states near humans, some at the goal
        velocity += rng.normal(0.0, 1.0, velocity.shape) * np.where(np.arange(episodes) % 2, 0.6, 0.1)[:, None]
        record = [b for b in np.flatnonzero(live) if sim.steps[b] % every == 0 or
                  np.linalg.norm(to_goal[b]) < 1.5 and sim.steps[b] < cfg.max_steps - 1]
        for b in record:
            branch = _branches(sim, b, N_ACTIONS)
            world = actions_to_world(table, np.repeat(obs.robot[b:b + 1], N_ACTIONS, 0), frame, kin)
            next_obs, reward, _, info = branch.step(world)
            branched.append((next_obs.robot, next_obs.humans, reward, info.outcome))
        next_obs, reward, done, info = sim.step(velocity, active=live)
        for b in record:  # the action taken does not matter: the stored state and the humans' next state do
            memory.add(obs.robot[b:b + 1], obs.humans[b:b + 1], np.zeros(1), reward[b:b + 1],
                       next_obs.robot[b:b + 1], next_obs.humans[b:b + 1], done[b:b + 1])
    return memory, branched


CASES = [("simple", "goal", "holonomic"), ("complex", "goal", "holonomic"), ("simple", "reference", "holonomic"),
         ("complex", "reference", "holonomic"), ("simple", "goal", "unicycle"), ("complex", "reference", "unicycle")]


@pytest.mark.parametrize("scenario,frame,kinematics", CASES)
def test_every_counterfactual_transition_is_the_simulators_step_from_the_stored_state(scenario, frame, kinematics):
    cfg = SimConfig.for_scenario(scenario, robot_kinematics=kinematics,
                                 rotation_constraint=math.pi / 4 if kinematics == "unicycle" else math.pi)
    memory, branched = _stored_and_branched(cfg, frame, episodes=16, every=3)
    n = memory.size[0]
    assert n == len(branched) >= 30
    batch = memory.gather(torch.arange(n)[None])
    every_action = torch.arange(N_ACTIONS).expand(1, n, N_ACTIONS)
    cf = counterfactual_batch(batch, every_action, torch.as_tensor(sim_action_table(cfg), dtype=torch.float32),
                              cfg.reward, cfg.time_step, frame, RobotKinematics.of(cfg), keep_terminal=True)
    robot = np.concatenate([r for r, *_ in branched])
    humans = np.concatenate([h for _, h, *_ in branched])
    want_robot, want_humans = to_planning_frame(robot, humans, frame)
    reward = np.concatenate([r for *_, r, _ in branched])
    outcome = np.concatenate([o for *_, o in branched])
    assert not (outcome == Outcome.TIMEOUT).any()
    done = (outcome == Outcome.COLLISION) | (outcome == Outcome.SUCCESS)
    np.testing.assert_allclose(cf["next_robot"][0].numpy(), want_robot, atol=2e-4)
    np.testing.assert_allclose(cf["next_humans"][0].numpy(), want_humans, atol=2e-4)
    np.testing.assert_allclose(cf["reward"][0].numpy(), reward, atol=2e-4)
    np.testing.assert_array_equal(cf["done"][0].numpy().astype(bool), done)
    assert (cf["action"][0] == every_action.reshape(1, -1)[0]).all()
    # the stored states lead to collisions, arrivals and ordinary steps
    assert (outcome == Outcome.COLLISION).sum() >= 5 and (outcome == Outcome.SUCCESS).sum() >= 5
    assert (outcome == Outcome.RUNNING).sum() >= n * N_ACTIONS // 2


def test_terminal_counterfactuals_weigh_nothing_when_terminal_transitions_are_dropped():
    cfg = SimConfig.for_scenario("simple")
    memory, _ = _stored_and_branched(cfg, "goal", episodes=4, every=9)
    n = memory.size[0]
    batch = memory.gather(torch.arange(n)[None])
    table = torch.as_tensor(sim_action_table(cfg), dtype=torch.float32)
    args = (batch, torch.arange(N_ACTIONS).expand(1, n, N_ACTIONS), table, cfg.reward, cfg.time_step, "goal",
            RobotKinematics.of(cfg))
    dropped, kept = counterfactual_batch(*args, keep_terminal=False), counterfactual_batch(*args, keep_terminal=True)
    assert dropped["done"].sum() > 0
    assert torch.equal(dropped["weight"], 1.0 - dropped["done"]) and torch.equal(kept["weight"], torch.ones(1, n * 81))


@pytest.mark.parametrize("dueling_mean", ["sample", "batch"])
def test_one_q_forward_of_the_states_gives_the_loss_of_the_k_transitions_spelled_out(dueling_mean):
    """The K counterfactuals of a state share it: Q(s, .) of the B states, gathered at the K actions, is the Q of the
    B * K transitions written out one by one (also for the batch-centred dueling Q: each state repeated K times keeps
    the batch mean)."""
    from sg_dqn_nav.methods import make_learner
    from sg_dqn_nav.methods.sg_dqn.learner import td_target

    cfg = SimConfig.for_scenario("simple")
    train_cfg = TrainConfig(counterfactual_actions=5, dueling_mean=dueling_mean)
    learner = make_learner("sg_dqn", train_cfg, cfg, [7])
    memory, _ = _stored_and_branched(cfg, "goal", episodes=4, every=5)
    batch = memory.gather(torch.arange(memory.size[0])[None])
    with torch.no_grad():
        q = learner.q_net(batch["robot"], batch["humans"], batch["mask"])
        cf = learner.counterfactual_batch(batch, q)
        shared = learner.counterfactual_loss(batch, cf)
        K = 5
        spelled = {name: batch[name].repeat_interleave(K, dim=1) for name in ("robot", "humans", "mask")}
        q_each = learner.q_net(spelled["robot"], spelled["humans"], spelled["mask"])
        q_sa = q_each.gather(-1, cf["action"][..., None]).squeeze(-1)
        err = (td_target(learner.q_net, cf, learner.step_discount, True) - q_sa) ** 2
        want = (err * cf["weight"]).sum(-1) / cf["weight"].sum(-1)
    torch.testing.assert_close(shared, want, rtol=1e-5, atol=1e-7)
    assert torch.equal(cf["action"].reshape(1, -1, K), q.topk(K, dim=-1).indices)


def test_the_chosen_actions_are_the_best_by_q_distinct_at_random_or_all():
    q = torch.randn(2, 7, N_ACTIONS)
    top = choose_actions(q, 5, "top_q")
    assert top.shape == (2, 7, 5)
    assert torch.equal(q.gather(-1, top).min(-1).values, q.topk(5, dim=-1).values[..., -1])
    gens = [torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)]
    drawn = choose_actions(q, 5, "random", gens)
    assert all(len(set(row.tolist())) == 5 for row in drawn.reshape(-1, 5))
    again = choose_actions(q, 5, "random", [torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)])
    assert torch.equal(drawn, again) and not torch.equal(drawn[0], drawn[1])
    # a seed that sits the update out draws nothing: its next draw is the one it would make alone
    sitting = [torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)]
    choose_actions(q, 5, "random", sitting, active=torch.tensor([True, False]))
    alone = torch.Generator().manual_seed(2)
    assert torch.equal(choose_actions(q[1:], 5, "random", [sitting[1]]), choose_actions(q[1:], 5, "random", [alone]))
    assert torch.equal(choose_actions(q, N_ACTIONS, "top_q"), torch.arange(N_ACTIONS).expand(2, 7, N_ACTIONS))


SMALL = dict(episodes=6, val_interval=3, target_update_episodes=3, val_cases=3, batch_size=16, updates_per_episode=4,
             parallel_envs=2, replay_capacity=800)


def _q_weights(out: Path) -> dict:
    return torch.load(out / "last.pt", weights_only=False)["q_net"]


@pytest.mark.parametrize("overrides", [dict(counterfactual_actions=5),
                                       dict(counterfactual_actions=5, counterfactual_choice="random",
                                            counterfactual_update="joint", policy="dueling_dqn", planning_depth=0)])
def test_counterfactual_training_changes_the_learning_and_resumes_exactly(tmp_path, overrides):
    cfg = TrainConfig(**SMALL, **overrides)
    straight = [tmp_path / "straight" / "a", tmp_path / "straight" / "b"]
    train_seeds(cfg, [7, 17], straight, progress=False)
    split = [tmp_path / "split" / "a", tmp_path / "split" / "b"]
    train_seeds(TrainConfig(**{**SMALL, **overrides, "episodes": 3}), [7, 17], split, progress=False)
    for out in split:
        state = torch.load(out / "train_state.pt", weights_only=False)
        state["train_config"]["episodes"] = 6
        torch.save(state, out / "train_state.pt")
    train_seeds(cfg, [7, 17], split, resume=True, progress=False)
    for a, b in zip(straight, split):
        wa, wb = _q_weights(a), _q_weights(b)
        assert all(torch.equal(wa[k], wb[k]) for k in wa)
    plain = [tmp_path / "plain" / "a", tmp_path / "plain" / "b"]
    train_seeds(TrainConfig(**{**SMALL, **overrides, "counterfactual_actions": 0}), [7, 17], plain, progress=False)
    wa, wp = _q_weights(straight[0]), _q_weights(plain[0])
    assert not all(torch.equal(wa[k], wp[k]) for k in wa)


@pytest.mark.parametrize("bad,message", [(dict(counterfactual_actions=82), "0 \\(off\\) to 81"),
                                         (dict(counterfactual_actions=-1), "0 \\(off\\) to 81"),
                                         (dict(counterfactual_actions=5, policy="lm_sarl"), "Q methods"),
                                         (dict(counterfactual_choice="best"), "counterfactual_choice must be"),
                                         (dict(counterfactual_update="twice"), "counterfactual_update must be")])
def test_bad_counterfactual_settings_are_refused_with_one_line(bad, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**bad)


def test_a_seed_with_random_counterfactuals_trains_in_a_group_as_alone(tmp_path):
    """Each seed draws its counterfactual actions from its own stream: in a group it ends with the parameters it gets
    alone (to the stacking's rounding, test_training_seeds.PARAM_TOL)."""
    cfg = TrainConfig(**dict(SMALL, counterfactual_actions=5, counterfactual_choice="random", batch_size=16))
    train_seeds(cfg, [7, 17], [tmp_path / "group" / "7", tmp_path / "group" / "17"], progress=False)
    train_seeds(cfg, [17], [tmp_path / "alone" / "17"], progress=False)
    group = torch.load(tmp_path / "group" / "17" / "train_state.pt", weights_only=False)["learner"]
    alone = torch.load(tmp_path / "alone" / "17" / "train_state.pt", weights_only=False)["learner"]
    assert torch.equal(group["counterfactual_rng"], alone["counterfactual_rng"])
    for key, value in alone["q_net"].items():
        assert torch.allclose(group["q_net"][key], value, atol=2e-5), key
