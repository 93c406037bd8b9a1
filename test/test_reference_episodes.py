"""Our simulator steps exactly like the reference simulator (nubot-nudt/SG-DQN @29957a2).

The fixture ``shared/reference/ref_episodes/`` holds 50 episodes per scenario recorded in the reference
(its README gives the format and the tolerances). Each episode is replayed open-loop: the initial crowd
through ``reset_to``, the robot's recorded actions, and the recorded goals through ``set_human_goals``
(a new goal's value comes from the reference's own random stream, so it is replayed; *when* a human gets
one is ours to reproduce, and is checked). Positions within 1e-6 m, rewards within 1e-9, the same event
at every step and the same outcome.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import BatchCrowdSim, CrowdSim, Outcome
from crowd_sim_node.reference_data import require_reference_dir

POS_TOL = 1e-6   # m (fixture README)
REWARD_TOL = 1e-9
OUTCOME_OF_EVENT = {"ReachGoal": Outcome.SUCCESS, "Collision": Outcome.COLLISION, "Timeout": Outcome.TIMEOUT}
EVENT_OF_OUTCOME = {"success": "ReachGoal", "collision": "Collision", "timeout": "Timeout"}


def _load(scenario: str) -> dict:
    path = require_reference_dir("ref_episodes") / f"{scenario}_cases000-049.json"
    data = json.loads(path.read_text())
    assert data["scenario"] == scenario and len(data["episodes"]) == 50
    return data


def _config(data: dict, **overrides) -> SimConfig:
    env = data["env"]
    cfg = SimConfig.for_scenario(data["scenario"], **overrides)
    # The fixture's settings are ours: a mismatch would make the comparison meaningless.
    assert (cfg.time_limit, cfg.time_step, cfg.circle_radius, cfg.square_width) == (
        env["time_limit"], env["time_step"], env["circle_radius"], env["square_width"])
    assert cfg.human_num == data["human_num"] and env["nonstop_human"] and not env["robot_visible"]
    return cfg


def _event(outcome: Outcome, discomfort: bool) -> str:
    if outcome != Outcome.RUNNING:
        return {v: k for k, v in OUTCOME_OF_EVENT.items()}[outcome]
    return "Discomfort" if discomfort else "Nothing"


def _goal_changes(traj: list[dict], init: np.ndarray) -> list[np.ndarray]:
    """changes[t]: (N,) bool, the humans whose recorded goal during step t differs from step t - 1's."""
    goals = [init[:, 2:4]] + [np.asarray(st["goals"]) for st in traj]
    return [(goals[t + 1] != goals[t]).any(-1) for t in range(len(traj))]


def _replay_single(cfg: SimConfig, ep: dict) -> dict:
    """Replay one episode through CrowdSim; asserts step by step, returns counts for the caller."""
    init = np.asarray(ep["init"]["humans"])
    sim = CrowdSim(cfg)
    obs = sim.reset_to(init)
    np.testing.assert_array_equal(obs.humans[:, 0:2], init[:, 0:2])
    np.testing.assert_array_equal(obs.humans[:, 2:4], 0.0)
    np.testing.assert_array_equal(obs.robot[0:2], (0.0, -4.0))
    changes = _goal_changes(ep["traj"], init)
    regoaled_after_last_step = np.zeros(len(init), bool)
    worst_pos = 0.0
    regoals = 0
    for t, st in enumerate(ep["traj"]):
        # Our own re-goal rule fired for exactly the humans the reference gave a new goal before step t.
        np.testing.assert_array_equal(regoaled_after_last_step, changes[t], err_msg=f"case {ep['case']} step {t}")
        sim.set_human_goals(st["goals"])
        res = sim.step(st["a"])
        where = f"case {ep['case']} step {t}"
        hpos, rpos = np.asarray(st["hpos"]), np.asarray(st["rpos"])
        np.testing.assert_allclose(res.observation.humans[:, 0:2], hpos, rtol=0, atol=POS_TOL, err_msg=where)
        np.testing.assert_allclose(res.observation.robot[0:2], rpos, rtol=0, atol=POS_TOL, err_msg=where)
        assert abs(res.reward - st["reward"]) <= REWARD_TOL, (where, res.reward, st["reward"])
        assert _event(res.outcome, res.discomfort) == st["info"], where
        worst_pos = max(worst_pos, float(np.abs(res.observation.humans[:, 0:2] - hpos).max()))
        regoaled_after_last_step = res.regoaled
        regoals += int(res.regoaled.sum())
        if t < len(ep["traj"]) - 1:
            assert not res.done, where
    assert res.done and res.outcome.name.lower() == ep["outcome"], ep["case"]
    assert len(ep["traj"]) == ep["steps"] and res.time == pytest.approx(ep["time"])
    discomfort = sum(st["info"] == "Discomfort" for st in ep["traj"])
    return {"worst_pos": worst_pos, "regoals": regoals, "discomfort": discomfort}


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_every_reference_episode_replays_exactly(scenario):
    data = _load(scenario)
    cfg = _config(data)
    totals = [_replay_single(cfg, ep) for ep in data["episodes"]]
    # The fixture exercises what the comparison is about: new goals (with the velocity reset) and discomfort.
    assert sum(t["regoals"] for t in totals) >= 20
    assert sum(t["discomfort"] for t in totals) >= 5


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_the_batched_simulator_replays_every_reference_episode(scenario):
    data = _load(scenario)
    cfg = _config(data)
    episodes = data["episodes"]
    B = len(episodes)
    batch = BatchCrowdSim(cfg, B)
    batch.reset_to(np.stack([np.asarray(ep["init"]["humans"]) for ep in episodes]))
    lengths = np.array([len(ep["traj"]) for ep in episodes])
    regoaled = np.zeros((B, cfg.human_num), bool)
    changes = [_goal_changes(ep["traj"], np.asarray(ep["init"]["humans"])) for ep in episodes]
    for t in range(lengths.max()):
        live = t < lengths
        actions = np.zeros((B, 2))
        for b in np.flatnonzero(live):
            st = episodes[b]["traj"][t]
            np.testing.assert_array_equal(regoaled[b], changes[b][t], err_msg=f"case {episodes[b]['case']} step {t}")
            batch.set_human_goals(b, st["goals"])
            actions[b] = st["a"]
        obs, reward, done, info = batch.step(actions)
        assert not (done & ~live).any()
        for b in np.flatnonzero(live):
            st, where = episodes[b]["traj"][t], f"case {episodes[b]['case']} step {t}"
            np.testing.assert_allclose(obs.humans[b, :, 0:2], st["hpos"], rtol=0, atol=POS_TOL, err_msg=where)
            np.testing.assert_allclose(obs.robot[b, 0:2], st["rpos"], rtol=0, atol=POS_TOL, err_msg=where)
            assert abs(reward[b] - st["reward"]) <= REWARD_TOL, where
            assert _event(Outcome(int(info.outcome[b])), bool(info.discomfort[b])) == st["info"], where
            assert bool(done[b]) == (t == lengths[b] - 1), where
        regoaled = info.regoaled
    assert batch.done.all()


@pytest.mark.parametrize("overrides, what", [
    ({"regoal_resets_velocity": False}, "velocity kept at a new goal"),
])
def test_the_old_behaviour_does_not_replay_the_reference(overrides, what):
    # The fixture discriminates: with the velocity kept at a new goal, some episode drifts beyond tolerance.
    data = _load("complex")
    cfg = _config(data, **overrides)
    failures = 0
    for ep in data["episodes"]:
        try:
            _replay_single(cfg, ep)
        except AssertionError:
            failures += 1
    assert failures >= 5, what


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_reference_case_seeds_draw_the_reference_crowds_and_new_goals(scenario):
    """``case_seeds='reference'``: test case k, drawn from the reference code's RandomState(2100 + k) in its order,
    is the recorded episode's starting crowd exactly, and every new goal the simulator draws itself (no replayed
    goals) is the recorded goal of that step exactly, in all 50 episodes."""
    data = _load(scenario)
    sim = CrowdSim(_config(data, case_seeds="reference"))
    regoals = 0
    for ep in data["episodes"]:
        assert ep["seed"] == 2100 + ep["case"]
        obs = sim.reset("test", ep["case"])
        init = np.asarray(ep["init"]["humans"])
        np.testing.assert_array_equal(obs.humans[:, 0:2], init[:, 0:2])
        np.testing.assert_array_equal(sim._batch.human_goal[0], init[:, 2:4])
        for t, st in enumerate(ep["traj"]):
            np.testing.assert_array_equal(sim._batch.human_goal[0], np.asarray(st["goals"]),
                                          err_msg=f"case {ep['case']} step {t}")
            res = sim.step(st["a"])
            regoals += int(res.regoaled.sum())
    assert regoals > 10  # the comparison covered drawn goals, not only the starting ones
