"""Every learned policy (SG-DQN, dueling DQN, LM-SARL, MP-RGL-Onestep): shapes and masking, invariance to a
rotation of the whole scene, checkpoint round trip and refusal of another policy's checkpoint; LM-SARL's
local map on a hand-built crowd; the one-step lookahead against a brute-force loop over the 81 actions."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import action_table, to_goal_frame
from crowd_sim_node.reward import compute_reward
from sg_dqn_nav.methods import make_learner
from sg_dqn_nav.common.registry import LEARNED_POLICIES, VALUE_POLICIES
from sg_dqn_nav.methods import make_policy
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.methods.lm_sarl import LMSARLValue, local_map
from sg_dqn_nav.methods.mp_rgl import MPRGLPredictor, MPRGLValue, translated_inputs
from sg_dqn_nav.methods.value_lookahead import (ValueModelConfig, constant_velocity, load_value_checkpoint,
                                                make_lookahead)

from scenes import random_world_state

torch.set_num_threads(1)
SIM = SimConfig.for_scenario("simple")


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, str]:
    """One untrained-but-random checkpoint per learned policy, written by its learner (as training does)."""
    out = tmp_path_factory.mktemp("ckpts")
    paths = {}
    for policy in LEARNED_POLICIES:
        learner = make_learner(policy, TrainConfig(policy=policy, planning_depth=0 if policy == "dueling_dqn" else 1),
                               SIM, [3])
        paths[policy] = str(learner.save_seed_checkpoint(0, out / f"{policy}.pt", SIM, {"policy": policy}))
    return paths


def value_nets(policy: str):
    torch.manual_seed(1)
    cfg = ValueModelConfig(policy=policy)
    value = (LMSARLValue if policy == "lm_sarl" else MPRGLValue)(cfg)
    return value, MPRGLPredictor(cfg) if policy == "mp_rgl" else None


@pytest.mark.parametrize("policy", VALUE_POLICIES)
def test_value_networks_take_any_crowd_and_padding_changes_nothing(policy):
    value, predictor = value_nets(policy)
    for n in (0, 1, 5, 11):
        r, h = torch.randn(3, 9), torch.randn(3, n, 5)
        v = value(r, h, torch.ones(3, n, dtype=torch.bool))
        assert v.shape == (3,) and torch.isfinite(v).all()
        padded = torch.cat([h, torch.randn(3, 4, 5) * 5], dim=1)
        mask = torch.cat([torch.ones(3, n, dtype=torch.bool), torch.zeros(3, 4, dtype=torch.bool)], dim=1)
        assert torch.allclose(value(r, padded, mask), v, atol=1e-5)
        if predictor is not None:
            p = predictor(r, h, torch.ones(3, n, dtype=torch.bool))
            assert p.shape == (3, n, 5)
            assert torch.allclose(predictor(r, padded, mask)[:, :n], p, atol=1e-5)


@pytest.mark.parametrize("policy", LEARNED_POLICIES)
def test_every_policy_is_invariant_to_a_rotation_and_translation_of_the_scene(policy, checkpoints):
    net = make_policy(policy, SIM, checkpoints[policy])
    rng = np.random.default_rng(4)
    for _ in range(3):
        robot, humans = random_world_state(rng, 5)
        v = net.predict(robot, humans)
        a = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(a), math.sin(a)
        rot = np.array([[c, -s], [s, c]])
        shift = rng.uniform(-3, 3, 2)
        r2, h2 = robot.copy(), humans.copy()
        r2[0:2], r2[2:4], r2[5:7] = rot @ robot[0:2] + shift, rot @ robot[2:4], rot @ robot[5:7] + shift
        h2[:, 0:2], h2[:, 2:4] = humans[:, 0:2] @ rot.T + shift, humans[:, 2:4] @ rot.T
        assert np.allclose(net.predict(r2, h2), rot @ v, atol=1e-5)


@pytest.mark.parametrize("policy", LEARNED_POLICIES)
def test_a_checkpoint_round_trips_and_other_policies_refuse_it(policy, checkpoints):
    net = make_policy(policy, SIM, checkpoints[policy])
    again = make_policy(policy, SIM, checkpoints[policy])
    robot, humans = random_world_state(np.random.default_rng(0), 5)
    assert np.array_equal(net.predict(robot, humans), again.predict(robot, humans))
    assert net.name == policy
    for other in (p for p in LEARNED_POLICIES if p != policy):
        with pytest.raises(ValueError, match=f"trained as '{policy}'"):
            make_policy(other, SIM, checkpoints[policy])
    with pytest.raises(ValueError, match="scenario"):
        make_policy(policy, SimConfig.for_scenario("complex"), checkpoints[policy])


def test_value_checkpoints_hold_the_networks_they_were_saved_with(checkpoints):
    ck = load_value_checkpoint(checkpoints["mp_rgl"], expect_policy="mp_rgl")
    learner = make_learner("mp_rgl", TrainConfig(policy="mp_rgl"), SIM, [3])
    for key, value in ck.value_net.state_dict().items():
        assert torch.equal(value, learner.value_net.state_dict()[key][0])
    for key, value in ck.predictor.state_dict().items():
        assert torch.equal(value, learner.predictor.state_dict()[key][0])
    assert ck.meta["train_info"]["policy"] == "mp_rgl"


def test_the_rgl_value_projection_is_an_option_and_older_checkpoints_load_without_it(tmp_path):
    from sg_dqn_nav.methods.mp_rgl import RGLGraph
    from sg_dqn_nav.methods.value_lookahead import save_value_checkpoint

    with_projection = ValueModelConfig(policy="mp_rgl")
    assert with_projection.rgl_value_projection  # the default: the SG-DQN code of the paper's release
    without = ValueModelConfig(policy="mp_rgl", rgl_value_projection=False)
    graph, plain = RGLGraph(with_projection), RGLGraph(without)
    assert plain.w_v is None and {k for k in graph.state_dict()} - {k for k in plain.state_dict()} == {
        "w_v.0.weight", "w_v.0.bias"}
    plain.load_state_dict({k: v for k, v in graph.state_dict().items() if not k.startswith("w_v.")})
    robot, humans = random_world_state(np.random.default_rng(5), 4)
    rg, hg = to_goal_frame(torch.tensor(robot[None], dtype=torch.float32),
                           torch.tensor(humans[None], dtype=torch.float32))
    mask = torch.ones(1, 4, dtype=torch.bool)
    with torch.no_grad():
        X, _ = graph.similarity(rg, hg, mask)
        # w_v is applied to what propagates: the same weights with and without it give other node features
        assert not torch.allclose(graph(rg, hg, mask), plain(rg, hg, mask))
        # ... and w_v = identity on ReLU features (X >= 0) gives the plain graph back
        graph.w_v[0].weight.copy_(torch.eye(X.shape[-1]))
        graph.w_v[0].bias.zero_()
        torch.testing.assert_close(graph(rg, hg, mask), plain(rg, hg, mask))

    # a checkpoint written before the option existed (no key in its model config) was trained without it
    value, predictor = MPRGLValue(without), MPRGLPredictor(without)
    path = save_value_checkpoint(tmp_path / "old.pt", value, predictor, SIM)
    data = torch.load(path, weights_only=False)
    del data["model_config"]["rgl_value_projection"]
    torch.save(data, path)
    old = load_value_checkpoint(path, expect_policy="mp_rgl")
    assert old.model_config.rgl_value_projection is False and old.value_net.graph.w_v is None
    new = load_value_checkpoint(save_value_checkpoint(tmp_path / "new.pt", MPRGLValue(), MPRGLPredictor(), SIM))
    assert new.model_config.rgl_value_projection and new.predictor.graph.w_v is not None
    from sg_dqn_nav.common.checkpoint import shipped_model

    # the shipped models are seeds of the six-seed sweeps (since 2026-12-22), trained with it: their checkpoints
    # say so and load the projection (the earlier seed-7 models, written before the option, loaded without it)
    for scenario in ("simple", "complex"):
        shipped = load_value_checkpoint(shipped_model(scenario, "mp_rgl"), scenario, "mp_rgl")
        assert shipped.model_config.rgl_value_projection is True
        assert shipped.value_net.graph.w_v is not None and shipped.predictor.graph.w_v is not None


def test_local_map_on_a_hand_built_crowd():
    humans = torch.tensor([[
        [0.0, 0.0, 1.0, 0.0, 0.3],    # 0: walks along +x, so its frame is the input frame
        [0.5, 0.5, 0.0, 1.0, 0.3],    # 1: cell (x 2, y 2) of human 0; walks along +y
        [1.5, -0.5, 1.0, 0.0, 0.3],   # 2: cell (3, 1) of human 0
        [0.2, 0.7, 0.0, 0.5, 0.3],    # 3: cell (2, 2) of human 0, with human 1
        [10.0, 10.0, 0.0, 0.0, 0.3],  # 4: outside every map
        [0.6, 0.6, 0.0, 0.0, 0.3],    # 5: padding, would be in cell (2, 2)
    ]])
    mask = torch.tensor([[True] * 5 + [False]])
    om = local_map(humans, mask)[0]
    assert om.shape == (6, 48)
    cell = lambda x, y: 3 * (4 * y + x)  # noqa: E731  (3 channels per cell, CrowdNav's 3 * index)
    m0 = om[0]
    assert m0[cell(2, 2):cell(2, 2) + 3].tolist() == pytest.approx([1.0, 0.0, 0.75])  # humans 1 and 3: mean vy
    assert m0[cell(3, 1):cell(3, 1) + 3].tolist() == pytest.approx([1.0, 1.0, 0.0])
    others = [i for i in range(16) if i not in (4 * 2 + 2, 4 * 1 + 3)]
    assert all(m0[3 * i:3 * i + 3].abs().sum() == 0 for i in others)
    # Human 1 walks along +y: human 0 at (-0.5, -0.5) is (-0.5, +0.5) in its frame -> cell (1, 2), and human 0's
    # velocity (1, 0) is (0, -1) there. Human 3 at (-0.3, +0.2) -> (0.2, 0.3) -> cell (2, 2), velocity (0.5, 0).
    m1 = om[1]
    assert m1[cell(1, 2):cell(1, 2) + 3].tolist() == pytest.approx([1.0, 0.0, -1.0], abs=1e-6)
    assert m1[cell(2, 2):cell(2, 2) + 3].tolist() == pytest.approx([1.0, 0.5, 0.0], abs=1e-6)
    assert om[4].abs().sum() == 0  # nobody within 2 m of human 4
    assert om[5].abs().sum() == 0  # padding has no map


@pytest.mark.parametrize("policy", VALUE_POLICIES)
def test_one_step_lookahead_equals_a_brute_force_loop_over_the_81_actions(policy):
    value, predictor = value_nets(policy)
    lookahead = make_lookahead(value, predictor, SIM, value.cfg)
    rng = np.random.default_rng(2)
    states = [random_world_state(rng, 5) for _ in range(3)]
    robot = torch.stack([torch.as_tensor(r, dtype=torch.float32) for r, _ in states])
    humans = torch.stack([torch.as_tensor(h, dtype=torch.float32) for _, h in states])
    rg, hg = to_goal_frame(robot, humans)
    mask = torch.ones(3, 5, dtype=torch.bool)
    with torch.no_grad():
        batched = lookahead.action_values(rg, hg, mask)
        actions = torch.as_tensor(action_table(), dtype=torch.float32)
        gamma = 0.9 ** (SIM.time_step * SIM.robot_v_pref)
        for b in range(3):
            r1, h1, m1 = rg[b:b + 1], hg[b:b + 1], mask[b:b + 1]
            nxt = constant_velocity(h1, SIM.time_step) if predictor is None else predictor(r1, h1, m1)
            for a in range(81):
                step = actions[a] * SIM.time_step
                rew = compute_reward(torch.zeros(2), step, r1[0, 5:7], float(r1[0, 4]), h1[0, :, 0:2],
                                     nxt[0, :, 0:2], h1[0, :, 4], SIM.reward)
                succ = r1.clone()
                succ[0, 0:2], succ[0, 2:4] = step, actions[a]
                r2, h2 = to_goal_frame(succ, nxt)
                expected = float(rew.reward) + gamma * float(value(r2, h2, m1)[0])
                assert float(batched[b, a]) == pytest.approx(expected, abs=1e-4)
        assert torch.equal(lookahead.plan(rg, hg, mask), batched.argmax(1))


@pytest.mark.parametrize("policy", VALUE_POLICIES)
def test_a_value_learner_trains_through_the_one_trainer_and_resumes_exactly(policy, tmp_path):
    from sg_dqn_nav.training.train import train

    # the split point (episode 2) is a target copy and a validation point, as a real interruption resumes from
    cfg = TrainConfig(policy=policy, episodes=4, val_interval=2, target_update_episodes=2, val_cases=2, batch_size=20,
                      updates_per_episode=3, parallel_envs=2)
    train(cfg, tmp_path / "full", progress=False)
    half = tmp_path / "half"
    train(TrainConfig(**{**cfg.to_dict(), "episodes": 2}), half, progress=False)
    state = torch.load(half / "train_state.pt", weights_only=False)
    state["train_config"]["episodes"] = 4  # continue the same run to 4 episodes
    # a train state written before input frames existed resumes as the goal-frame run it was
    del state["train_config"]["input_frame"]
    torch.save(state, half / "train_state.pt")
    if policy == "mp_rgl":
        with pytest.raises(ValueError, match="input_frame 'goal' there, 'translated' now"):
            train(TrainConfig(**{**cfg.to_dict(), "input_frame": "translated"}), half, resume=True,
                  progress=False)
    train(cfg, half, resume=True, progress=False)
    a = load_value_checkpoint(tmp_path / "full" / "last.pt", expect_policy=policy)
    b = load_value_checkpoint(half / "last.pt", expect_policy=policy)
    assert a.meta["train_info"]["episodes"] == 4
    for key, value in a.value_net.state_dict().items():
        assert torch.equal(value, b.value_net.state_dict()[key]), key
    # `select` re-validates a value baseline's checkpoints with its own lookahead
    from sg_dqn_nav.training.selection import select_checkpoint

    winner, candidates = select_checkpoint(tmp_path / "full", val_cases=3, top=2)
    assert winner in candidates and all(c.val["cases"] == 3 for c in candidates)


@pytest.mark.parametrize("policy", VALUE_POLICIES)
def test_traced_predict_chooses_what_the_eager_lookahead_chooses(policy, checkpoints):
    """predict() runs a trace per crowd-size bucket with masked padding (N > 50 eagerly): it must decide as the
    eager lookahead on the unpadded crowd."""
    net = make_policy(policy, SIM, checkpoints[policy])
    rng = np.random.default_rng(5)
    for n in (0, 1, 4, 5, 7, 10, 13, 50, 53):
        for _ in range(2 if n > 10 else 8):
            robot, humans = random_world_state(rng, n)
            net.predict(robot, humans)
            r, h = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                                 torch.as_tensor(humans, dtype=torch.float32)[None])
            eager = net.lookahead.plan(r, h, torch.ones(1, n, dtype=torch.bool))
            assert net.last_action == int(eager[0]), n
    assert net._plan_world.built == (5, 10, 20, 50)


@pytest.mark.parametrize("policy", VALUE_POLICIES)
def test_batched_validation_decides_in_chunks_as_in_one_call(policy, checkpoints, monkeypatch):
    """`select`'s batched validation splits a lookahead batch into calls of LOOKAHEAD_CANDIDATES_PER_CALL
    (state, action, human) triples: every state must get the action the whole batch in one call gives it."""
    import sg_dqn_nav.methods.value_lookahead as value_lookahead
    import sg_dqn_nav.training.selection as selection

    net = make_policy(policy, SIM, checkpoints[policy])
    calls = []
    real_plan = net.lookahead.plan
    monkeypatch.setattr(net.lookahead, "plan", lambda r, h, m: calls.append(len(r)) or real_plan(r, h, m))
    rng = np.random.default_rng(11)
    states = [random_world_state(rng, 10) for _ in range(37)]
    robot, humans = np.stack([s[0] for s in states]), np.stack([s[1] for s in states])
    chunked = selection.make_batch_policy(net.lookahead, net.planning_actions)(robot, humans)
    per_call = value_lookahead.LOOKAHEAD_CANDIDATES_PER_CALL // (81 * 10)
    assert calls == [per_call] * (37 // per_call) + [37 % per_call]
    monkeypatch.setattr(value_lookahead, "LOOKAHEAD_CANDIDATES_PER_CALL", 10 ** 9)
    whole = selection.make_batch_policy(net.lookahead, net.planning_actions)(robot, humans)
    assert calls[-1] == 37
    np.testing.assert_array_equal(chunked, whole)


@pytest.mark.parametrize("net_class", [LMSARLValue, MPRGLValue, MPRGLPredictor])
def test_a_seed_stack_computes_each_seed_as_its_own_network(net_class):
    """Three seeds' networks stacked (as `train --seeds` trains them) give, per seed, what that seed's plain
    network gives on the same states, to float rounding."""
    from sg_dqn_nav.common.layers import unstack_seed

    cfg = ValueModelConfig(policy="lm_sarl" if net_class is LMSARLValue else "mp_rgl")
    torch.manual_seed(3)
    stack = net_class(cfg, seeds=3)
    with torch.no_grad():  # distinct weights per seed (a fresh stack starts from copies of one initialisation)
        for p in stack.parameters():
            p.add_(0.1 * torch.randn_like(p))
    rng = np.random.default_rng(4)
    worlds = [random_world_state(rng, 5) for _ in range(3 * 7)]
    rg, hg = to_goal_frame(torch.tensor(np.stack([w[0] for w in worlds]), dtype=torch.float32),
                           torch.tensor(np.stack([w[1] for w in worlds]), dtype=torch.float32))
    robot, humans = rg.view(3, 7, 9), hg.view(3, 7, 5, 5)
    mask = torch.ones(3, 7, 5, dtype=torch.bool)
    mask[1, 2, 3:] = False
    with torch.no_grad():
        stacked_out = stack(robot, humans, mask)
        for s in range(3):
            alone = net_class(cfg)
            alone.load_state_dict(unstack_seed(stack, s))
            torch.testing.assert_close(stacked_out[s], alone(robot[s], humans[s], mask[s]), rtol=1e-5, atol=1e-5)


def test_translated_inputs_are_the_reference_codes_trans_no_rotation():
    """From a goal-frame state, ``translated_inputs`` gives what the SG-DQN code's ``trans_no_rotation`` computes
    from the world-frame state (theta = pi/2, our simulator's robot): robot [theta, theta, vx, vy, radius, d_goal,
    atan2(gy - py, gx - px), v_pref, theta], humans [px - px_r, py - py_r, vx, vy, radius], world axes."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        robot, humans = random_world_state(rng, 4)
        robot[5:7] = rng.uniform(-4, 4, 2)  # goals in every direction, behind the robot too
        rg, hg = to_goal_frame(torch.tensor(robot[None]), torch.tensor(humans[None]))
        rt, ht = translated_inputs(rg, hg)
        d = robot[5:7] - robot[0:2]
        expected_robot = [math.pi / 2, math.pi / 2, robot[2], robot[3], robot[4], np.hypot(*d),
                          math.atan2(d[1], d[0]), robot[7], math.pi / 2]
        np.testing.assert_allclose(rt[0].numpy(), expected_robot, atol=1e-9)
        expected_humans = humans.copy()
        expected_humans[:, 0:2] -= robot[0:2]
        np.testing.assert_allclose(ht[0].numpy(), expected_humans, atol=1e-9)


def test_a_translated_mp_rgl_value_sees_world_axes_and_its_checkpoint_keeps_the_option(tmp_path):
    """input_frame='translated' (an MP-RGL diagnostic) feeds the value graph world axes: V changes with a
    rotation of the scene where the goal-frame V does not; the option travels in the checkpoint, the traced
    predict() decides as the eager lookahead, and the other policies and bad names are refused."""
    with pytest.raises(ValueError, match="not available to lm_sarl"):
        TrainConfig(policy="lm_sarl", input_frame="translated")
    with pytest.raises(ValueError, match="input_frame must be one of"):
        TrainConfig(policy="mp_rgl", input_frame="world")
    with pytest.raises(ValueError, match="not available to lm_sarl"):
        ValueModelConfig(policy="lm_sarl", input_frame="translated")
    learner = make_learner("mp_rgl", TrainConfig(policy="mp_rgl", input_frame="translated"), SIM, [3])
    path = learner.save_seed_checkpoint(0, tmp_path / "translated.pt", SIM, {})
    ck = load_value_checkpoint(path, expect_policy="mp_rgl")
    assert ck.model_config.input_frame == "translated"
    goal_net = MPRGLValue(ValueModelConfig(policy="mp_rgl"))
    goal_net.load_state_dict(ck.value_net.state_dict())  # the same weights, fed the goal frame
    rng = np.random.default_rng(12)
    robot, humans = random_world_state(rng, 5)
    a = 0.9
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    r2, h2 = robot.copy(), humans.copy()
    r2[0:2], r2[2:4], r2[5:7] = rot @ robot[0:2], rot @ robot[2:4], rot @ robot[5:7]
    h2[:, 0:2], h2[:, 2:4] = humans[:, 0:2] @ rot.T, humans[:, 2:4] @ rot.T
    mask = torch.ones(1, 5, dtype=torch.bool)
    values = {}
    with torch.no_grad():
        for name, (r, h) in {"scene": (robot, humans), "rotated": (r2, h2)}.items():
            rg, hg = to_goal_frame(torch.tensor(r[None], dtype=torch.float32),
                                   torch.tensor(h[None], dtype=torch.float32))
            values[name] = (float(ck.value_net(rg, hg, mask)), float(goal_net(rg, hg, mask)))
    assert values["scene"][1] == pytest.approx(values["rotated"][1], abs=1e-5)  # goal frame: invariant
    assert abs(values["scene"][0] - values["rotated"][0]) > 1e-4  # world axes: not
    assert values["scene"][0] != pytest.approx(values["scene"][1], abs=1e-4)  # the option changes what V sees
    net = make_policy("mp_rgl", SIM, str(path))
    for n in (3, 7):
        robot, humans = random_world_state(rng, n)
        net.predict(robot, humans)
        r, h = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                             torch.as_tensor(humans, dtype=torch.float32)[None])
        assert net.last_action == int(net.lookahead.plan(r, h, torch.ones(1, n, dtype=torch.bool))[0])
