"""SG-DQN: network shapes and masking, frame invariance, the planner (Eq. 12), the TD target,
checkpoints, and exact resume of training."""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from crowd_sim_node.config import RewardConfig, SimConfig
from crowd_sim_node.frames import action_table, to_goal_frame
from sg_dqn_nav.common.optim import SeedAdam
from sg_dqn_nav.common.learner import model_loss
from sg_dqn_nav.methods.sg_dqn.learner import td_loss
from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel
from sg_dqn_nav.common.layers import stack_seeds
from sg_dqn_nav.common.settings import PlannerConfig
from sg_dqn_nav.methods.sg_dqn.planner import RolloutPlanner
from sg_dqn_nav.training.selection import select_checkpoint, validate_checkpoint
from sg_dqn_nav.methods.sg_dqn.policy import Checkpoint, SGDQNPolicy, load_checkpoint, save_checkpoint
from sg_dqn_nav.training.train import ReplayMemory, train
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.tools.curves import read_train_log

from scenes import random_world_state

torch.set_num_threads(1)
ACTIONS = torch.as_tensor(action_table(), dtype=torch.float32)
GAMMA = 0.9 ** 0.25


def as_batch(robot, humans):
    r, h = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                         torch.as_tensor(humans, dtype=torch.float32)[None])
    return r, h, torch.ones(1, h.shape[1], dtype=torch.bool)


@pytest.fixture(scope="module")
def nets():
    torch.manual_seed(0)
    return DuelingQNetwork(), EnvironmentModel()


def test_q_shapes_and_any_number_of_humans(nets):
    q_net, env_model = nets
    for n in (0, 1, 5, 12):
        r, h, m = torch.randn(3, 9), torch.randn(3, n, 5), torch.ones(3, n, dtype=torch.bool)
        q, att = q_net(r, h, m, return_attention=True)
        assert q.shape == (3, 81) and torch.isfinite(q).all()
        assert len(att) == 2 and att[0].shape == (3, n + 1, n + 1)
        assert torch.allclose(att[0].sum(-1), torch.ones(3, n + 1))
        assert env_model(r, h, m).shape == (3, n, 5)


def test_padding_humans_changes_nothing(nets):
    q_net, env_model = nets
    r, h = torch.randn(4, 9), torch.randn(4, 5, 5)
    m = torch.ones(4, 5, dtype=torch.bool)
    padded = torch.cat([h, torch.randn(4, 3, 5) * 10], dim=1)
    pm = torch.cat([m, torch.zeros(4, 3, dtype=torch.bool)], dim=1)
    assert torch.allclose(q_net(r, h, m), q_net(r, padded, pm), atol=1e-5)
    assert torch.allclose(env_model(r, h, m), env_model(r, padded, pm)[:, :5], atol=1e-5)


def test_humans_never_attend_to_the_invisible_robot(nets):
    q_net, _ = nets
    _, att = q_net(torch.randn(2, 9), torch.randn(2, 4, 5), torch.ones(2, 4, dtype=torch.bool), return_attention=True)
    for a in att:
        assert torch.all(a[:, 1:, 0] == 0)
        assert torch.all(a[:, 0, :] > 0)  # the robot attends to itself and to every human


def test_dueling_advantages_are_mean_centred_per_sample(nets):
    q_net, _ = nets
    r, h, m = torch.randn(5, 9), torch.randn(5, 3, 5), torch.ones(5, 3, dtype=torch.bool)
    z = q_net.trunk(q_net.encoder(r, h, m)[0][:, 0])
    q = q_net(r, h, m)
    assert torch.allclose(q.mean(dim=1), q_net.value(z).squeeze(1), atol=1e-5)


def test_goal_frame_makes_q_invariant_to_rotating_the_scene(nets):
    q_net, env_model = nets
    rng = np.random.default_rng(3)
    robot, humans = random_world_state(rng, 5)
    policy = SGDQNPolicy.__new__(SGDQNPolicy)  # a policy over the untrained nets
    ck = Checkpoint(q_net, env_model, SimConfig(), q_net.cfg, {})
    SGDQNPolicy.__init__(policy, ck, depth=1, width=10)
    q0 = q_net(*as_batch(robot, humans))
    v0 = policy.predict(robot, humans)
    a0 = policy.last_action
    for angle in (0.7, 2.5, -1.9):
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s], [s, c]])
        shift = np.array([3.0, -1.5])
        r2, h2 = robot.copy(), humans.copy()
        r2[0:2], r2[2:4], r2[5:7] = rot @ robot[0:2] + shift, rot @ robot[2:4], rot @ robot[5:7] + shift
        r2[8] = robot[8] + angle
        h2[:, 0:2] = humans[:, 0:2] @ rot.T + shift
        h2[:, 2:4] = humans[:, 2:4] @ rot.T
        assert torch.allclose(q_net(*as_batch(r2, h2)), q0, atol=1e-4)
        v = policy.predict(r2, h2)
        assert policy.last_action == a0
        assert np.allclose(v, rot @ v0, atol=1e-5)


@pytest.mark.parametrize("depth", [0, 1, 2])
def test_traced_predict_chooses_what_the_eager_planner_chooses(nets, depth):
    """predict() runs a TorchScript trace per crowd-size bucket, the crowd padded with masked humans (N = 5
    and 10 unpadded, N > 50 eagerly); it must decide exactly as the eager planner on the unpadded crowd."""
    q_net, env_model = nets
    ck = Checkpoint(q_net, env_model, SimConfig(), q_net.cfg, {})
    policy = SGDQNPolicy(ck, depth=depth, width=10)
    eager = RolloutPlanner(q_net, env_model, ACTIONS, RewardConfig(), PlannerConfig(depth=depth, width=10))
    rng = np.random.default_rng(depth)
    for n in (0, 1, 4, 5, 7, 10, 13, 50, 53):
        for _ in range(8 if n > 10 else 20):
            robot, humans = random_world_state(rng, n)
            policy.predict(robot, humans)
            assert policy.last_action == int(eager.plan(*as_batch(robot, humans))[0]), n
    assert policy._plan_world.built == (5, 10, 20, 50)


class StubQ(nn.Module):
    """Q(s, a) = base[a] + c * d_goal(s): a hand-analysable value function."""

    def __init__(self, base: torch.Tensor, c: float) -> None:
        super().__init__()
        self.base, self.c = base, c

    def forward(self, robot, humans, mask):
        return self.base[None, :] + self.c * robot[:, 5:6]


class StubModel(nn.Module):
    """Humans move with constant velocity."""

    def forward(self, robot, humans, mask):
        nxt = humans.clone()
        nxt[..., 0:2] = humans[..., 0:2] + 0.25 * humans[..., 2:4]
        return nxt


def hand_q_d(base: np.ndarray, c: float, d_goal: float, depth: int, k: int, reward_cfg: RewardConfig,
             origin=(0.0, 0.0), terminal_mask: bool = True) -> np.ndarray:
    """Eq. 12 computed by hand for a scene without humans: returns Q^depth(s, a) for all 81 actions
    (NaN outside the top-k); the robot is at ``origin`` of the goal frame of the root, goal (d_goal0, 0)."""
    q = base + c * d_goal
    if depth == 0:
        return q
    out = np.full(81, np.nan)
    top = np.argsort(-q, kind="stable")[:k]
    acts = action_table()
    for a in top:
        nxt = acts[a] * 0.25
        d_next = float(np.linalg.norm(np.array([d_goal, 0.0]) - nxt))
        d_now = d_goal
        reward = reward_cfg.progress_weight * (d_now - d_next)
        done = d_next < reward_cfg.goal_radius
        if done:
            reward += reward_cfg.success_reward
        child = hand_q_d(base, c, d_next, depth - 1, k, reward_cfg, terminal_mask=terminal_mask)
        v_next = 0.0 if done and terminal_mask else np.nanmax(child)
        out[a] = (depth * q[a] + reward + GAMMA * v_next) / (depth + 1)
    return out


@pytest.mark.parametrize("depth,width,d_goal,terminal_mask", [(1, 10, 3.0, True), (2, 4, 3.0, True), (1, 81, 3.0, True),
                                                               (1, 81, 0.4, True), (1, 81, 0.4, False)])
def test_planner_equals_eq12_on_a_hand_built_tree(depth, width, d_goal, terminal_mask):
    """Eq. 12; at 0.4 m from the goal some candidates arrive: with the terminal mask their bootstrap is zero,
    without it (the reference planner, an evaluation-time switch) it is gamma max Q(s')."""
    torch.manual_seed(1)
    base = torch.randn(81) * 0.05
    c = -0.3
    rc = RewardConfig()
    planner = RolloutPlanner(StubQ(base, c), StubModel(), ACTIONS, rc,
                             PlannerConfig(depth=depth, width=width, terminal_mask=terminal_mask))
    robot = torch.tensor([[0, 0, 0, 0, 0.3, d_goal, 0, 1.0, 0]], dtype=torch.float32)
    humans = torch.zeros(1, 0, 5)
    mask = torch.zeros(1, 0, dtype=torch.bool)
    expected = hand_q_d(base.double().numpy(), c, d_goal, depth, width, rc, terminal_mask=terminal_mask)
    refined, top_a = planner._refined(robot, humans, mask, planner.q_values(robot, humans, mask), depth)
    got = np.full(81, np.nan)
    got[top_a[0].numpy()] = refined[0].numpy()
    assert np.allclose(np.nan_to_num(got, nan=-99), np.nan_to_num(expected, nan=-99), atol=1e-4)
    assert int(planner.plan(robot, humans, mask)[0]) == int(np.nanargmax(expected))


def test_planner_with_k1_or_d0_is_greedy_q(nets):
    q_net, env_model = nets
    rng = np.random.default_rng(5)
    robot = torch.randn(16, 9)
    humans = torch.as_tensor(rng.normal(size=(16, 5, 5)), dtype=torch.float32)
    mask = torch.ones(16, 5, dtype=torch.bool)
    greedy = q_net(robot, humans, mask).argmax(1)
    for cfg in (PlannerConfig(depth=0), PlannerConfig(depth=1, width=1), PlannerConfig(depth=3, width=1)):
        planner = RolloutPlanner(q_net, env_model, ACTIONS, RewardConfig(), cfg)
        assert torch.equal(planner.plan(robot, humans, mask), greedy)


def test_planner_avoids_a_predicted_collision():
    """Q prefers the action straight into a human; the rollout's collision penalty overturns it."""
    base = torch.zeros(81)
    straight_fast = 0 * 5 + 4 + 1  # heading 0 (towards the goal), 1.0 m/s
    base[straight_fast] = 0.5
    planner = RolloutPlanner(StubQ(base, 0.0), StubModel(), ACTIONS, RewardConfig(), PlannerConfig(depth=1, width=10))
    robot = torch.tensor([[0, 0, 0, 0, 0.3, 4.0, 0, 1.0, 0]], dtype=torch.float32)
    human = torch.tensor([[[0.75, 0.0, -0.5, 0.0, 0.3]]])  # head-on, 0.75 m ahead
    mask = torch.ones(1, 1, dtype=torch.bool)
    greedy = PlannerConfig(depth=0)
    greedy_planner = RolloutPlanner(StubQ(base, 0.0), None, ACTIONS, RewardConfig(), greedy)
    assert int(greedy_planner.plan(robot, human, mask)) == straight_fast
    assert int(planner.plan(robot, human, mask)[0]) != straight_fast


def _seed_batch(batch: dict) -> dict:
    """A plain (B, ...) batch as the seed-stacked (1, B, ...) layout of the trainer."""
    return {k: v[None] for k, v in batch.items()}


def test_double_dqn_target_and_done_masking():
    torch.manual_seed(2)
    q_net, target = DuelingQNetwork(), DuelingQNetwork()
    B = 6
    batch = {
        "robot": torch.randn(B, 9), "humans": torch.randn(B, 3, 5), "mask": torch.ones(B, 3, dtype=torch.bool),
        "action": torch.randint(0, 81, (B,)), "reward": torch.randn(B), "next_robot": torch.randn(B, 9),
        "next_humans": torch.randn(B, 3, 5), "next_mask": torch.ones(B, 3, dtype=torch.bool),
        "done": torch.tensor([0, 1, 0, 1, 0, 0], dtype=torch.float32),
    }
    with torch.no_grad():
        q_sa = q_net(batch["robot"], batch["humans"], batch["mask"]).gather(1, batch["action"][:, None]).squeeze(1)
        a_next = q_net(batch["next_robot"], batch["next_humans"], batch["next_mask"]).argmax(1)
        next_target_q = target(batch["next_robot"], batch["next_humans"], batch["next_mask"])
        v_next = next_target_q.gather(1, a_next[:, None]).squeeze(1)
        y = batch["reward"] + GAMMA * (1 - batch["done"]) * v_next
        expected = torch.mean((y - q_sa) ** 2).item()
        plain_max = next_target_q.max(1).values
        y_plain = batch["reward"] + GAMMA * (1 - batch["done"]) * plain_max
        expected_plain = torch.mean((y_plain - q_sa) ** 2).item()
    stacked = _seed_batch(dict(batch, next_target_q=next_target_q))
    q_stack = stack_seeds([q_net])
    assert td_loss(q_stack, stacked, GAMMA, double_dqn=True).item() == pytest.approx(expected, rel=1e-5)
    assert td_loss(q_stack, stacked, GAMMA, double_dqn=False).item() == pytest.approx(expected_plain, rel=1e-5)
    # done transitions bootstrap nothing: their target is the reward alone
    assert torch.allclose(y[batch["done"] == 1], batch["reward"][batch["done"] == 1])


def _filled_memory(rng, seeds: int = 1, n: int = 40, humans_n: int = 3) -> ReplayMemory:
    mem = ReplayMemory(64, humans_n, seeds)
    for s in range(seeds):
        states = [random_world_state(rng, humans_n) for _ in range(n)]
        robots, humans = np.stack([st[0] for st in states]), np.stack([st[1] for st in states])
        mem.add(robots, humans, rng.integers(0, 81, n), rng.normal(size=n), robots, humans + 0.05,
                (rng.random(n) < 0.3).astype(float), seed=s)
    return mem


class _Targets:
    """The learner side of ReplayMemory.sync_target_q: a target network seed stack."""

    def __init__(self, stack):
        self.stack = stack

    def target_values(self, robot, humans, mask):
        with torch.no_grad():
            return self.stack(robot, humans, mask)


def test_one_backward_and_seed_adam_equal_the_two_separate_torch_adam_updates():
    """Q and the environment model in one seed stack each, one backward of the summed losses and one
    SeedAdam step, give the paper's two updates (Q with Adam, then the model with Adam) within float error."""
    torch.manual_seed(3)
    rng = np.random.default_rng(3)
    mem = _filled_memory(rng)
    q_a, m_a, target = DuelingQNetwork(), EnvironmentModel(), DuelingQNetwork()
    q_b, m_b = stack_seeds([q_a]), stack_seeds([m_a])
    opt_q, opt_m = torch.optim.Adam(q_a.parameters(), lr=1e-3), torch.optim.Adam(m_a.parameters(), lr=1e-3)
    opt_joint = SeedAdam([q_b, m_b], 1, lr=1e-3)
    mem.sync_target_q(_Targets(stack_seeds([target])))
    assert not mem.target_stale[0, : mem.size[0]].any()
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        batch = mem.sample(16, [gen], [True])
        plain = {k: v[0] for k, v in batch.items()}
        # the paper's two updates on the plain networks, written out
        opt_q.zero_grad()
        q_sa = q_a(plain["robot"], plain["humans"], plain["mask"]).gather(1, plain["action"][:, None]).squeeze(1)
        with torch.no_grad():
            a_next = q_a(plain["next_robot"], plain["next_humans"], plain["next_mask"]).argmax(1)
            v_next = plain["next_target_q"].gather(1, a_next[:, None]).squeeze(1)
            y = plain["reward"] + GAMMA * (1 - plain["done"]) * v_next
        loss_q = torch.mean((y - q_sa) ** 2)
        loss_q.backward()
        opt_q.step()
        opt_m.zero_grad()
        ((m_a(plain["robot"], plain["humans"], plain["mask"]) - plain["pred_target"]) ** 2).mean().backward()
        opt_m.step()
        # the trainer's: one backward of the summed per-seed losses, one SeedAdam step over both stacks
        opt_joint.zero_grad()
        joint_q = td_loss(q_b, batch, GAMMA, True)
        (joint_q + model_loss(m_b, batch)).sum().backward()
        opt_joint.step()
        assert float(joint_q[0].detach()) == pytest.approx(float(loss_q.detach()), rel=1e-5)
    # Equal within float error: a batched matmul rounds differently from F.linear, and Adam normalises the
    # gradients of parameters whose true gradient is ~0 (the attention's query biases, noise of 1e-13), so
    # those drift by up to lr * steps * 1e-13 / eps ~ 1e-7 .. 1e-5; the networks' outputs agree to 1e-5.
    for a, b in [(q_a, q_b), (m_a, m_b)]:
        for (name, pa), pb in zip(a.named_parameters(), b.parameters()):
            assert torch.allclose(pa, pb[0], atol=5e-5), name
    batch = mem.sample(32, [gen], [True])
    with torch.no_grad():
        args = (batch["robot"], batch["humans"], batch["mask"])
        assert torch.allclose(q_a(*(x[0] for x in args)), q_b(*args)[0], atol=1e-5)
        assert torch.allclose(m_a(*(x[0] for x in args)), m_b(*args)[0], atol=1e-5)
    # a new transition and a target copy make the cache stale again
    robots, humans = random_world_state(rng, 3)
    mem.add(robots[None], humans[None], np.array([0]), np.zeros(1), robots[None], humans[None], np.zeros(1))
    assert mem.target_stale[0, 40] and not mem.target_stale[0, :40].any()
    mem.invalidate_target_q()
    assert mem.target_stale[0, : mem.size[0]].all()


@pytest.mark.filterwarnings("ignore:grad and param do not obey the gradient layout contract")
def test_seed_adam_skips_inactive_seeds_and_counts_steps_per_seed():
    torch.manual_seed(5)
    nets = [DuelingQNetwork() for _ in range(3)]
    stack = stack_seeds(nets)
    opt = SeedAdam([stack], 3, lr=1e-2)
    alone = copy.deepcopy(nets[2])
    opt_alone = torch.optim.Adam(alone.parameters(), lr=1e-2)
    r, h, m = torch.randn(3, 4, 9), torch.randn(3, 4, 2, 5), torch.ones(3, 4, 2, dtype=torch.bool)
    before = [p.detach().clone() for p in stack.parameters()]
    for step in range(4):
        active = torch.tensor([step % 2 == 0, False, True])  # seed 0 every other step, seed 1 never
        opt.zero_grad()
        (stack(r, h, m).pow(2).mean(dim=(1, 2)) * active).sum().backward()
        opt.step(active)
        opt_alone.zero_grad()
        alone(r[2], h[2], m[2]).pow(2).mean().backward()
        opt_alone.step()
    assert opt.steps() == [2.0, 0.0, 4.0]
    for p, p0 in zip(stack.parameters(), before):
        assert torch.equal(p[1], p0[1])       # never active: untouched
    assert sum(not torch.equal(p[0], p0[0]) for p, p0 in zip(stack.parameters(), before)) > 20  # active: moved
    # seed 2 = torch's Adam on that network alone, within float error: compared as functions, because at
    # lr 1e-2 Adam turns the rounding noise of parameters with a ~zero true gradient (attention biases) into
    # visible, harmless parameter drift (see the test above)
    with torch.no_grad():
        for probe in range(3):
            torch.manual_seed(100 + probe)
            x = (torch.randn(4, 9), torch.randn(4, 2, 5), torch.ones(4, 2, dtype=torch.bool))
            assert torch.allclose(alone(*x), stack(*(v[None].expand(3, *v.shape) for v in x))[2], atol=1e-5)


@pytest.mark.filterwarnings("ignore:grad and param do not obey the gradient layout contract")
def test_seed_adam_parts_step_alone_and_their_states_round_trip():
    """Two parts (Q, environment model): stepping both is the one-part update bit for bit, a step of part 0 leaves
    part 1 untouched (not moved by its momentum, no step counted), and the training state keeps the one-part form
    until the parts' step counts differ, then one entry per part, which loads back exactly."""
    torch.manual_seed(6)
    r, h, m = torch.randn(2, 4, 9), torch.randn(2, 4, 2, 5), torch.ones(2, 4, 2, dtype=torch.bool)

    def build(parts):
        torch.manual_seed(7)
        q, env = stack_seeds([DuelingQNetwork() for _ in range(2)]), stack_seeds([EnvironmentModel() for _ in range(2)])
        return q, env, SeedAdam([q, env], 2, lr=1e-3, parts=parts)

    def loss(q, env):
        return q(r, h, m).pow(2).mean(dim=(1, 2)) + env(r, h, m).pow(2).mean(dim=(1, 2, 3))

    active = torch.ones(2, dtype=torch.bool)
    (q1, env1, one), (q2, env2, two) = build(None), build([1, 1])
    for _ in range(3):
        one.minimize(loss(q1, env1), active)
        two.minimize(loss(q2, env2), active)
    assert torch.equal(one.flat, two.flat)
    assert set(two.seed_state(0)) == {"exp_avg", "exp_avg_sq", "steps"}
    assert torch.equal(two.seed_state(1)["exp_avg"], one.seed_state(1)["exp_avg"])
    env_before = [p.detach().clone() for p in env2.parameters()]
    two.minimize(q2(r, h, m).pow(2).mean(dim=(1, 2)), active, parts=[0])
    assert all(torch.equal(p, p0) for p, p0 in zip(env2.parameters(), env_before))
    state = two.seed_state(0)
    assert [part["steps"] for part in state["parts"]] == [4.0, 3.0]
    _, _, three = build([1, 1])
    three.load_seed_state(0, state)
    three.load_seed_state(1, one.seed_state(1))  # the one-part form, cut into the parts
    assert [p["steps"] for p in three.seed_state(0)["parts"]] == [4.0, 3.0]
    assert torch.equal(three.seed_state(1)["exp_avg_sq"], one.seed_state(1)["exp_avg_sq"])
    with pytest.raises(ValueError, match="parts"):
        SeedAdam([q1, env1], 2, lr=1e-3, parts=[2, 1])


def test_folded_attention_equals_the_layers_applied_in_turn():
    torch.manual_seed(4)
    layer = EnvironmentModel().encoder.layers[0]
    h = torch.randn(3, 5, 32)
    adjacency = torch.ones(3, 5, 5, dtype=torch.bool)
    _, alpha = layer(h, adjacency)
    q = layer.att_q(layer.query(h))
    k = layer.att_k(layer.key(h))
    expected = torch.softmax(torch.nn.functional.leaky_relu(q + k.transpose(1, 2), 0.2), dim=-1)
    assert torch.allclose(alpha, expected, atol=1e-6)


def test_replay_memory_stores_goal_frame_and_model_targets():
    rng = np.random.default_rng(0)
    mem = ReplayMemory(4, 2, seeds=2)
    robots = np.stack([random_world_state(rng, 2)[0] for _ in range(3)])
    humans = np.stack([random_world_state(rng, 2)[1] for _ in range(3)])
    nxt = humans + 0.1
    mem.add(robots, humans, np.array([1, 2, 3]), np.array([0.1, 0.2, 0.3]), robots, nxt, np.array([0, 0, 1]), seed=1)
    mem.add(robots[:2], humans[:2], np.array([4, 5]), np.zeros(2), robots[:2], nxt[:2], np.zeros(2), seed=1)
    assert mem.size == [0, 4] and mem.pos == [0, 1]  # circular, per seed
    assert mem.action[1].tolist() == [5, 2, 3, 4]
    _, target = to_goal_frame(robots[1:2], nxt[1:2])
    assert np.allclose(mem.pred_target[1, 1].numpy(), target[0], atol=1e-6)
    assert torch.all(mem.robot[1, :, 0:2] == 0)
    # sampling draws only for active seeds, from each seed's own generator
    g0, g1 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)
    state0 = g0.get_state()
    batch = mem.sample(5, [g0, g1], [False, True])
    assert torch.equal(g0.get_state(), state0)
    assert batch["action"].shape == (2, 5) and set(batch["action"][1].tolist()) <= {2, 3, 4, 5}


def test_checkpoint_round_trip_and_refusals(tmp_path: Path, nets):
    q_net, env_model = nets
    cfg = SimConfig.for_scenario("complex")
    path = save_checkpoint(tmp_path / "m.pt", q_net, env_model, cfg, {"episodes": 3})
    ck = load_checkpoint(path, expect_scenario="complex")
    assert ck.sim_config == cfg and ck.meta["train_info"]["episodes"] == 3
    r, h, m = torch.randn(2, 9), torch.randn(2, 10, 5), torch.ones(2, 10, dtype=torch.bool)
    assert torch.equal(ck.q_net(r, h, m), q_net(r, h, m))
    assert torch.equal(ck.env_model(r, h, m), env_model(r, h, m))
    with pytest.raises(ValueError, match="trained on the 'complex' scenario"):
        load_checkpoint(path, expect_scenario="simple")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable torch checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not an sg_dqn_nav checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    data = torch.load(path, weights_only=False)
    data["action_space"]["n_actions"] = 25
    torch.save(data, tmp_path / "actions.pt")
    with pytest.raises(ValueError, match="action space"):
        load_checkpoint(tmp_path / "actions.pt")
    data = torch.load(path, weights_only=False)
    data["model_config"]["embed"] = 16
    torch.save(data, tmp_path / "sizes.pt")
    with pytest.raises(ValueError, match="do not fit"):
        load_checkpoint(tmp_path / "sizes.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def test_policy_rejects_bad_state(nets):
    q_net, env_model = nets
    ck = Checkpoint(q_net, env_model, SimConfig(), q_net.cfg, {})
    policy = SGDQNPolicy(ck)
    robot, humans = random_world_state(np.random.default_rng(1), 3)
    with pytest.raises(ValueError, match="shape"):
        policy.predict(robot[:5], humans)
    bad = humans.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        policy.predict(robot, bad)
    assert policy.predict(robot, np.zeros((0, 5))).shape == (2,)


TINY = dict(episodes=6, val_interval=3, target_update_episodes=3, val_cases=3, batch_size=16,
            updates_per_episode=4, parallel_envs=2, replay_capacity=500)


def _weights(path: Path) -> dict:
    return torch.load(path, weights_only=False)["q_net"]


def test_training_writes_its_files_and_resumes_exactly(tmp_path: Path):
    straight = tmp_path / "straight"
    train(TrainConfig(**TINY), straight, progress=False)
    for name in ("best.pt", "last.pt", "train_state.pt", "train_log.csv", "val_log.json", "training_curves.png"):
        assert (straight / name).exists(), name
    ck = load_checkpoint(straight / "last.pt")
    assert ck.meta["train_info"]["episodes"] == 6
    assert sorted(p.name for p in straight.glob("ckpt_*.pt")) == ["ckpt_0.pt", "ckpt_3.pt", "ckpt_6.pt"]
    # `sg-dqn-nav select`: the top 2 by their 3-case validation, re-validated on 4 validation cases
    winner, candidates = select_checkpoint(straight, val_cases=4, top=2)
    assert len(candidates) == 2 and all(c.val["cases"] == 4 for c in candidates)
    assert winner in candidates
    assert (winner.val["success"], winner.val["avg_return"]) == max((c.val["success"], c.val["avg_return"])
                                                                    for c in candidates)
    again = validate_checkpoint(winner.path, 4)  # deterministic
    assert {k: v for k, v in again.items() if k != "run_time_ms"} == {k: v for k, v in winner.val.items()
                                                                      if k != "run_time_ms"}
    # the same run interrupted after 3 episodes and resumed gives bit-identical weights
    split = tmp_path / "split"
    cfg3 = TrainConfig(**dict(TINY, episodes=3))
    train(cfg3, split, progress=False)
    state = torch.load(split / "train_state.pt", weights_only=False)
    state["train_config"]["episodes"] = 6  # continue the same run to 6 episodes
    torch.save(state, split / "train_state.pt")
    train(TrainConfig(**TINY), split, resume=True, progress=False)
    a, b = _weights(straight / "last.pt"), _weights(split / "last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)


def _log_column(out: Path, name: str) -> list[float]:
    return [row[name] for row in read_train_log(out / "train_log.csv")]


def test_the_training_log_counts_cpu_time_across_a_resume(tmp_path: Path):
    """cpu_time_s (the processes' CPU seconds, what runs that shared the cores unevenly compare by) grows and
    carries over a resume; a state saved before it was counted makes it unknown, and the log still writes."""
    train(TrainConfig(**dict(TINY, episodes=3)), tmp_path / "run", progress=False)
    first = _log_column(tmp_path / "run", "cpu_time_s")
    assert len(first) == 3 and 0 < first[0] <= first[-1]
    state = torch.load(tmp_path / "run" / "train_state.pt", weights_only=False)
    state["train_config"]["episodes"] = 6
    torch.save(state, tmp_path / "run" / "train_state.pt")
    train(TrainConfig(**TINY), tmp_path / "run", resume=True, progress=False)
    resumed = _log_column(tmp_path / "run", "cpu_time_s")
    assert resumed[:3] == first and resumed[3] > first[-1]
    val = json.loads((tmp_path / "run" / "val_log.json").read_text())  # the clocks at each validation point
    assert [v["episode"] for v in val] == [0, 3, 6]
    assert 0 < val[0]["cpu_time_s"] < val[1]["cpu_time_s"] <= resumed[3] < val[2]["cpu_time_s"]
    assert val[1]["wall_time_s"] < val[2]["wall_time_s"]
    # a state and history written before 2026-12-25: no CPU time in them
    train(TrainConfig(**dict(TINY, episodes=3)), tmp_path / "old", progress=False)
    state = torch.load(tmp_path / "old" / "train_state.pt", weights_only=False)
    del state["cpu_elapsed"]
    for row in state["history"]:
        del row["cpu_time_s"]
    state["train_config"]["episodes"] = 6
    torch.save(state, tmp_path / "old" / "train_state.pt")
    train(TrainConfig(**TINY), tmp_path / "old", resume=True, progress=False)
    old = _log_column(tmp_path / "old", "cpu_time_s")
    assert len(old) == 6 and all(math.isnan(v) for v in old)
    wall = _log_column(tmp_path / "old", "wall_time_s")
    assert wall[0] > 0 and wall[5] > 0


def test_resume_refuses_a_different_config(tmp_path: Path):
    train(TrainConfig(**dict(TINY, episodes=3)), tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"different config \(learning_rate 0.0005 there, 0.001 now\)"):
        train(TrainConfig(**dict(TINY, episodes=3, learning_rate=1e-3)), tmp_path, resume=True, progress=False)
    state = torch.load(tmp_path / "train_state.pt", weights_only=False)
    del state["format"]  # as written before the seed-batched trainer
    torch.save(state, tmp_path / "train_state.pt")
    with pytest.raises(ValueError, match="older sg_dqn_nav"):
        train(TrainConfig(**dict(TINY, episodes=6)), tmp_path, resume=True, progress=False)


def test_target_copies_follow_their_own_period(tmp_path: Path, monkeypatch):
    """target_update_episodes shorter than val_interval: the target is still copied every C episodes."""
    copies: list[int] = []
    real = ReplayMemory.invalidate_target_q

    def counting(self):
        copies.append(1)
        real(self)

    monkeypatch.setattr(ReplayMemory, "invalidate_target_q", counting)
    train(TrainConfig(**dict(TINY, episodes=6, val_interval=6, target_update_episodes=2)), tmp_path, progress=False)
    assert len(copies) == 3  # after episodes 2, 4 and 6
    assert [v["episode"] for v in json.loads((tmp_path / "val_log.json").read_text())] == [0, 6]
