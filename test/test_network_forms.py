"""The Q networks' form switches (issue 38, step 3): the reference code's LeakyReLU(-0.2), its attention form, its
batch-wide dueling mean, its absolute environment model, and its shuffled replay sampling; each is the function it
names, keeps the invariants every form must keep, and trains and resumes exactly."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from crowd_sim_node.config import RewardConfig, SimConfig
from crowd_sim_node.frames import action_table
from sg_dqn_nav.methods.sg_dqn.learner import SGDQNLearner, td_target
from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel, ModelConfig
from sg_dqn_nav.common.layers import stack_seeds, unstack_seed
from sg_dqn_nav.common.settings import PlannerConfig
from sg_dqn_nav.methods.sg_dqn.planner import RolloutPlanner, planner_terminal_mask
from sg_dqn_nav.common.settings import Q_NETWORK_FORMS
from sg_dqn_nav.methods.sg_dqn.policy import load_checkpoint
from sg_dqn_nav.training.train import ReplayMemory, train
from sg_dqn_nav.training.config import TrainConfig

torch.set_num_threads(1)
REFERENCE_FORMS = {name: choices[1] for name, choices in Q_NETWORK_FORMS.items()}
ACTIONS = torch.as_tensor(action_table(), dtype=torch.float32)


def _batch(B: int, N: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(B, 9, generator=g), torch.randn(B, N, 5, generator=g), torch.ones(B, N, dtype=torch.bool)


def test_reference_leaky_is_a_leaky_relu_of_slope_minus_0_2_in_the_encoders_and_the_model_head():
    torch.manual_seed(0)
    q = DuelingQNetwork(ModelConfig(activation="reference_leaky"))
    env = EnvironmentModel(ModelConfig(activation="reference_leaky"))
    robot = torch.randn(6, 9)
    first, second = q.encoder.robot_encoder[0], q.encoder.robot_encoder[2]
    hidden = first(robot)
    assert (hidden < 0).any()  # the slope is exercised
    by_hand = second(torch.where(hidden < 0, -0.2 * hidden, hidden))
    expected = torch.where(by_hand < 0, -0.2 * by_hand, by_hand)
    assert torch.allclose(q.encoder.robot_encoder(robot), expected)
    assert (q.encoder.robot_encoder(robot) >= 0).all()  # a negative slope maps every output to >= 0
    head_hidden = env.head[0](torch.randn(4, 32))
    assert torch.allclose(env.head[1](head_hidden), F.leaky_relu(head_hidden, -0.2))
    # the dueling head keeps ReLU (the reference's DuelingDQN does not use its helper mlp)
    assert isinstance(q.trunk[1], torch.nn.ReLU)


def test_reference_attention_is_an_mlp_on_the_concatenated_node_features_and_a_plain_weighted_sum():
    torch.manual_seed(1)
    q = DuelingQNetwork(ModelConfig(attention_form="reference"))
    layer = q.encoder.layers[0]
    h = torch.randn(2, 4, 32)
    adjacency = torch.ones(2, 4, 4, dtype=torch.bool)
    adjacency[:, 1:, 0] = False
    out, alpha = layer(h, adjacency)
    w1 = torch.cat([layer.att_i.weight, layer.att_j.weight], dim=1)  # (64, 2 * 32) on [h_i || h_j]
    for b in range(2):
        logits = torch.empty(4, 4)
        for i in range(4):
            for j in range(4):
                pair = F.relu(w1 @ torch.cat([h[b, i], h[b, j]]) + layer.att_i.bias)
                logits[i, j] = F.relu(layer.att_out(pair))[0]
        logits = logits.masked_fill(~adjacency[b], -1e9)
        want_alpha = torch.softmax(logits, dim=-1)
        assert torch.allclose(alpha[b], want_alpha, atol=1e-6)
        assert torch.allclose(out[b], want_alpha @ h[b], atol=1e-5)  # no weight matrix, no nonlinearity
    assert not hasattr(layer, "query")


@pytest.mark.parametrize("form", sorted(REFERENCE_FORMS))
def test_every_form_keeps_padding_out_and_the_robot_invisible(form):
    cfg = ModelConfig(**{form: REFERENCE_FORMS[form]})
    torch.manual_seed(2)
    q, env = DuelingQNetwork(cfg), EnvironmentModel(cfg)
    r, h, m = _batch(4, 5)
    padded = torch.cat([h, torch.randn(4, 3, 5) * 10], dim=1)
    pm = torch.cat([m, torch.zeros(4, 3, dtype=torch.bool)], dim=1)
    assert torch.allclose(q(r, h, m), q(r, padded, pm), atol=1e-5)
    assert torch.allclose(env(r, h, m), env(r, padded, pm)[:, :5], atol=1e-5)
    _, att = q(r, h, m, return_attention=True)
    assert all(torch.all(a[:, 1:, 0] == 0) for a in att)


def test_batch_centred_q_subtracts_one_advantage_mean_per_seed_and_call():
    cfg = ModelConfig(dueling_mean="batch")
    nets = []
    for seed in (3, 4):
        torch.manual_seed(seed)
        nets.append(DuelingQNetwork(cfg))
    r, h, m = _batch(5, 3)
    for net in nets:
        z = net.trunk(net.encoder(r, h, m)[0][:, 0])
        adv = net.advantage(z)
        assert torch.allclose(net(r, h, m), net.value(z) + adv - adv.mean(), atol=1e-5)
        # one sample's values depend on the others of its batch (the reference's coupling) ...
        assert not torch.allclose(net(r[:1], h[:1], m[:1]), net(r, h, m)[:1], atol=1e-4)
    # ... but not on the other seeds of a stack: seed s of a stack is network s alone
    stack = stack_seeds(nets)
    out = stack(r.expand(2, -1, -1), h.expand(2, -1, -1, -1), m.expand(2, -1, -1))
    for s, net in enumerate(nets):
        assert torch.allclose(out[s], net(r, h, m), atol=1e-5)
    assert unstack_seed(stack, 1).keys() == nets[1].state_dict().keys()


def test_batch_centred_decisions_do_not_depend_on_the_rest_of_the_batch():
    """The constant a batch-wide mean adds is common to every candidate of a state, so the planner decides each state
    as alone, provided it compares no value against a fixed zero: with that Q form it runs without the terminal mask."""
    cfg = ModelConfig(dueling_mean="batch")
    assert not planner_terminal_mask(cfg) and planner_terminal_mask(ModelConfig())
    torch.manual_seed(5)
    q, env = DuelingQNetwork(cfg), EnvironmentModel(cfg)
    planner = RolloutPlanner(q, env, ACTIONS, RewardConfig(),
                             PlannerConfig(depth=1, width=10, terminal_mask=planner_terminal_mask(cfg)))
    r, h, m = _batch(12, 5, seed=6)
    together = planner.plan(r, h, m)
    alone = torch.cat([planner.plan(r[i:i + 1], h[i:i + 1], m[i:i + 1]) for i in range(12)])
    assert torch.equal(together, alone)


def test_the_absolute_environment_model_predicts_the_next_state_itself():
    torch.manual_seed(7)
    absolute = EnvironmentModel(ModelConfig(env_model_output="absolute"))
    residual = EnvironmentModel(ModelConfig())
    residual.load_state_dict(absolute.state_dict())  # the same parameters, two readings of the head
    r, h, m = _batch(3, 4)
    H, _ = absolute.encoder(r, h, m)
    assert torch.allclose(absolute(r, h, m), absolute.head(H[:, 1:]), atol=1e-6)
    assert torch.allclose(residual(r, h, m), h + absolute(r, h, m), atol=1e-5)


def _filled_memory(sizes: list[int]) -> ReplayMemory:
    memory = ReplayMemory(400, 2, seeds=len(sizes))
    rng = np.random.default_rng(0)
    for s, n in enumerate(sizes):
        robot = np.column_stack([rng.normal(size=(n, 4)), np.full(n, 0.3), rng.normal(size=(n, 2)), np.ones(n),
                                 np.full(n, math.pi / 2)])
        humans = rng.normal(size=(n, 2, 5))
        # reward = the transition's own index: a batch says which transitions it holds
        memory.add(robot, humans, np.zeros(n, int), np.arange(n, dtype=float), robot, humans, np.zeros(n), seed=s)
    return memory


def test_shuffled_sampling_is_one_pass_of_a_fresh_permutation_per_episode():
    memory = _filled_memory([300, 45])
    gens = [torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)]
    batches = list(memory.shuffled_batches(20, 6, gens, [True, True]))
    assert len(batches) == 6
    seen = torch.cat([b["reward"][0] for b, _ in batches]).long()
    assert len(set(seen.tolist())) == 120 and seen.max() < 300  # no transition twice within the episode's pass
    # seed 1 holds 45 transitions: two full slices, then it sits the later updates out
    assert [takes for _, takes in batches] == [[True, True]] * 2 + [[True, False]] * 4
    second = torch.cat([b["reward"][1] for b, _ in batches[:2]]).long()
    assert len(set(second.tolist())) == 40 and second.max() < 45
    # the next episode draws a new permutation from the same stream; the stream reproduces it
    again = [torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)]
    list(memory.shuffled_batches(20, 6, again, [True, True]))
    first_next = next(memory.shuffled_batches(20, 6, gens, [True, True]))[0]["reward"][0]
    assert torch.equal(first_next, next(memory.shuffled_batches(20, 6, again, [True, True]))[0]["reward"][0])
    assert not torch.equal(first_next, batches[0][0]["reward"][0])
    # an inactive seed draws nothing from its stream
    state = gens[1].get_state()
    list(memory.shuffled_batches(20, 2, gens, [True, False]))
    assert torch.equal(gens[1].get_state(), state)


def test_a_batch_centred_learner_computes_its_targets_per_minibatch():
    train_cfg = TrainConfig(dueling_mean="batch", batch_size=8)
    learner = SGDQNLearner(train_cfg, SimConfig(), [7])
    assert learner.target_width == 0 and not learner.planner.cfg.terminal_mask
    memory = ReplayMemory(400, 2, seeds=1, target_width=learner.target_width)
    src = _filled_memory([50])
    for f in ReplayMemory.FIELDS:
        getattr(memory, f)[:, :50] = getattr(src, f)[:, :50]
    memory.size, memory.pos = [50], [50]
    memory.sync_target_q(learner)  # nothing to cache
    with torch.no_grad():
        learner.target_net.advantage[-1].bias.add_(torch.linspace(-1, 1, 81))  # target != online
    batch = memory.sample(8, [torch.Generator().manual_seed(0)], [True])
    filled = {**batch, "next_target_q": learner.target_values(batch["next_robot"], batch["next_humans"],
                                                              batch["next_mask"])}
    y = td_target(learner.q_net, filled, learner.step_discount, True)
    next_online = learner.q_net(batch["next_robot"], batch["next_humans"], batch["next_mask"])
    next_target = learner.target_net(batch["next_robot"], batch["next_humans"], batch["next_mask"])
    chosen = next_target.gather(-1, next_online.argmax(-1, keepdim=True))[..., 0]
    by_hand = batch["reward"] + learner.step_discount * chosen
    assert torch.allclose(y, by_hand, atol=1e-5)
    before = {k: v.clone() for k, v in learner.q_net.state_dict().items()}
    losses = learner.update(batch, torch.tensor([True]))
    assert torch.isfinite(losses).all()
    assert any(not torch.equal(before[k], v) for k, v in learner.q_net.state_dict().items())


TINY = dict(episodes=4, val_interval=2, target_update_episodes=2, val_cases=2, batch_size=16,
            updates_per_episode=6, parallel_envs=2, replay_capacity=500, **REFERENCE_FORMS,
            replay_sampling="shuffled", input_frame="reference")


def test_a_run_with_every_reference_form_saves_them_and_resumes_exactly(tmp_path: Path):
    straight = tmp_path / "straight"
    train(TrainConfig(**TINY), straight, progress=False)
    ck = load_checkpoint(straight / "last.pt")
    assert {k: getattr(ck.model_config, k) for k in REFERENCE_FORMS} == REFERENCE_FORMS
    split = tmp_path / "split"
    train(TrainConfig(**dict(TINY, episodes=2)), split, progress=False)
    state = torch.load(split / "train_state.pt", weights_only=False)
    state["train_config"]["episodes"] = 4
    torch.save(state, split / "train_state.pt")
    train(TrainConfig(**TINY), split, resume=True, progress=False)
    a = torch.load(straight / "last.pt", weights_only=False)
    b = torch.load(split / "last.pt", weights_only=False)
    for net in ("q_net", "env_model"):
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net])


def test_the_forms_are_refused_for_the_value_methods_and_checked_by_name():
    with pytest.raises(ValueError, match="attention_form shape the Q networks"):
        TrainConfig(policy="mp_rgl", attention_form="reference")
    with pytest.raises(ValueError, match="dueling_mean must be one of"):
        TrainConfig(dueling_mean="per_sample")
    with pytest.raises(ValueError, match="replay_sampling must be one of"):
        TrainConfig(replay_sampling="epoch")
    with pytest.raises(ValueError, match="activation must be one of"):
        ModelConfig(activation="tanh")
