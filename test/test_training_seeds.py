"""Several seeds trained at once (one process, seed-stacked networks) are independent learners, each the
same as that seed trained alone; every learned policy goes through the one trainer."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from sg_dqn_nav.methods import make_policy
from sg_dqn_nav.training.selection import select_checkpoint
from sg_dqn_nav.methods.sg_dqn.policy import load_checkpoint
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.training.train import train, train_seeds

torch.set_num_threads(1)
# Six episodes in rounds of two, 25 updates per episode: 150 minibatch updates per seed (the first round's
# memory may still be short of a batch: then that seed skips its updates, as alone).
SMALL = dict(episodes=6, val_interval=3, target_update_episodes=2, val_cases=3, batch_size=16,
             updates_per_episode=25, parallel_envs=2, replay_capacity=800)
# A seed's forward and backward are bit-identical in any stack size; what remains are reductions over the
# stacked batch (the per-seed loss means) whose rounding can depend on the stack size: after 150 updates
# parameters agree to ~3e-6 (docs/design.md states the tolerance).
PARAM_TOL = 2e-5
OUTPUT_TOL = 2e-5


def _state(out: Path) -> dict:
    return torch.load(out / "train_state.pt", weights_only=False)


def _q_outputs(path: Path) -> torch.Tensor:
    ck = load_checkpoint(path)
    torch.manual_seed(0)
    r, h = torch.randn(16, 9), torch.randn(16, 5, 5)
    with torch.no_grad():
        return ck.q_net(r, h, torch.ones(16, 5, dtype=torch.bool))


@pytest.fixture(scope="module")
def group_and_alone(tmp_path_factory):
    base = tmp_path_factory.mktemp("seeds")
    cfg = TrainConfig(**SMALL)
    train_seeds(cfg, [7, 17], [base / "group" / "seed_7", base / "group" / "seed_17"], progress=False)
    for seed in (7, 17):
        train(TrainConfig(**dict(SMALL, seed=seed)), base / f"alone_{seed}", progress=False)
    return base


@pytest.mark.parametrize("seed", [7, 17])
def test_a_seed_in_a_group_collects_the_same_first_round_as_alone(group_and_alone, seed):
    g, a = _state(group_and_alone / "group" / f"seed_{seed}"), _state(group_and_alone / f"alone_{seed}")
    # The first round (2 episodes) precedes every update: identical transitions, actions and outcomes.
    first = SMALL["parallel_envs"]
    hist_g, hist_a = g["history"][:first], a["history"][:first]
    for hg, ha in zip(hist_g, hist_a):
        assert (hg["outcome"], hg["time"], hg["total_reward"]) == (ha["outcome"], ha["time"], ha["total_reward"])
    steps = int(sum(round(h["time"] / 0.25) for h in hist_g))
    n = min(steps, g["memory"]["size"], a["memory"]["size"])
    assert n > 0
    for field in ("robot", "humans", "action", "reward", "next_robot"):
        assert torch.equal(g["memory"][field][:n], a["memory"][field][:n]), field


@pytest.mark.parametrize("seed", [7, 17])
def test_a_seed_in_a_group_ends_with_the_parameters_it_gets_alone(group_and_alone, seed):
    g, a = _state(group_and_alone / "group" / f"seed_{seed}"), _state(group_and_alone / f"alone_{seed}")
    assert g["episodes_done"] == a["episodes_done"] == 6
    assert g["learner"]["optimizer"]["steps"] == a["learner"]["optimizer"]["steps"] > 0
    for net in ("q_net", "env_model", "target_net"):
        for key, value in a["learner"][net].items():
            assert torch.allclose(g["learner"][net][key], value, atol=PARAM_TOL), (net, key)
    out_g = _q_outputs(group_and_alone / "group" / f"seed_{seed}" / "last.pt")
    out_a = _q_outputs(group_and_alone / f"alone_{seed}" / "last.pt")
    assert torch.allclose(out_g, out_a, atol=OUTPUT_TOL)
    # ... and the two seeds really are different learners
    other = 17 if seed == 7 else 7
    assert not torch.allclose(out_g, _q_outputs(group_and_alone / f"alone_{other}" / "last.pt"), atol=1e-2)


def test_a_seed_folder_holds_a_one_seed_run_that_select_and_evaluate_take(group_and_alone):
    folder = group_and_alone / "group" / "seed_17"
    for name in ("best.pt", "last.pt", "train_state.pt", "train_log.csv", "val_log.json", "training_curves.png",
                 "config.json", "ckpt_0.pt", "ckpt_3.pt", "ckpt_6.pt"):
        assert (folder / name).exists(), name
    info = load_checkpoint(folder / "last.pt").meta["train_info"]
    assert info["seed"] == 17 and info["policy"] == "sg_dqn" and info["episodes"] == 6
    assert json.loads((folder / "config.json").read_text())["train"]["seed"] == 17
    winner, _ = select_checkpoint(folder, val_cases=3, top=2)
    policy = make_policy("sg_dqn", SimConfig.for_scenario("simple"), winner.path)
    assert policy.predict(np.array([0, -4, 0, 0, 0.3, 0, 4, 1, 1.57]), np.zeros((0, 5))).shape == (2,)


def test_perturbing_one_seed_leaves_the_other_unchanged(tmp_path):
    """Garbage transitions in seed 17's memory change seed 17 and nothing of seed 7 (no shared statistic)."""
    rng = np.random.default_rng(0)

    def poison_seed_1(memory):
        n = 64
        robot = np.column_stack([rng.normal(size=(n, 4)), np.full(n, 0.3), rng.normal(size=(n, 2)), np.ones(n),
                                 np.full(n, 1.57)])
        humans = rng.normal(size=(n, 5, 5)) * 3
        humans[..., 4] = 0.3
        memory.add(robot, humans, rng.integers(0, 81, n), rng.normal(size=n) * 100, robot, humans, np.zeros(n), seed=1)

    cfg = TrainConfig(**dict(SMALL, episodes=4, val_interval=4))
    clean = [tmp_path / "clean" / "a", tmp_path / "clean" / "b"]
    dirty = [tmp_path / "dirty" / "a", tmp_path / "dirty" / "b"]
    train_seeds(cfg, [7, 17], clean, progress=False)
    train_seeds(cfg, [7, 17], dirty, progress=False, prefill=poison_seed_1)
    for key, value in _state(clean[0])["learner"]["q_net"].items():
        assert torch.equal(_state(dirty[0])["learner"]["q_net"][key], value), key
    changed = [k for k, v in _state(clean[1])["learner"]["q_net"].items()
               if not torch.equal(_state(dirty[1])["learner"]["q_net"][k], v)]
    assert len(changed) > 10


def test_a_group_resumes_exactly(tmp_path):
    # Split at 3 episodes, a validation point and a target copy of the straight run too (the end of a run
    # always copies the target).
    small = dict(SMALL, target_update_episodes=3)
    cfg6 = TrainConfig(**small)
    straight = [tmp_path / "straight" / "a", tmp_path / "straight" / "b"]
    train_seeds(cfg6, [7, 17], straight, progress=False)
    split = [tmp_path / "split" / "a", tmp_path / "split" / "b"]
    train_seeds(TrainConfig(**dict(small, episodes=3)), [7, 17], split, progress=False)
    for out in split:  # continue the same runs to 6 episodes
        st = _state(out)
        st["train_config"]["episodes"] = 6
        torch.save(st, out / "train_state.pt")
    train_seeds(cfg6, [7, 17], split, resume=True, progress=False)
    for a, b in zip(straight, split):
        wa = torch.load(a / "last.pt", weights_only=False)["q_net"]
        wb = torch.load(b / "last.pt", weights_only=False)["q_net"]
        assert all(torch.equal(wa[k], wb[k]) for k in wa)
    # one seed's folder missing its state: refused
    (split[1] / "train_state.pt").unlink()
    with pytest.raises(ValueError, match="resume together"):
        train_seeds(cfg6, [7, 17], split, resume=True, progress=False)


def _without_clocks(val_log: Path) -> list[dict]:
    """A validation log without the run's clocks (two runs of the same numbers took their own time)."""
    return [{k: v for k, v in entry.items() if k not in ("wall_time_s", "cpu_time_s")}
            for entry in json.loads(val_log.read_text())]


def test_a_run_stopped_before_its_first_episode_resumes_exactly_and_validates_episode_0_once(tmp_path, monkeypatch):
    from sg_dqn_nav.training.train import SeedGroupTrainer

    cfg = TrainConfig(**dict(SMALL, episodes=3))
    straight = [tmp_path / "straight" / "a", tmp_path / "straight" / "b"]
    train_seeds(cfg, [7, 17], straight, progress=False)

    class Stopped(Exception):
        pass

    def stop(self, n):
        raise Stopped  # as a kill right after the episode-0 validation wrote its train state

    split = [tmp_path / "split" / "a", tmp_path / "split" / "b"]
    with monkeypatch.context() as m:
        m.setattr(SeedGroupTrainer, "collect_round", stop)
        with pytest.raises(Stopped):
            train_seeds(cfg, [7, 17], split, progress=False)
    assert all(_state(out)["episodes_done"] == 0 for out in split)
    train_seeds(cfg, [7, 17], split, resume=True, progress=False)
    for a, b in zip(straight, split):
        assert [v["episode"] for v in json.loads((b / "val_log.json").read_text())] == [0, 3]
        assert _without_clocks(a / "val_log.json") == _without_clocks(b / "val_log.json")
        wa = torch.load(a / "last.pt", weights_only=False)["q_net"]
        wb = torch.load(b / "last.pt", weights_only=False)["q_net"]
        assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_dueling_dqn_trains_at_depth_0_through_the_same_trainer(tmp_path):
    cfg = TrainConfig(**dict(SMALL, episodes=2, val_interval=2, policy="dueling_dqn", planning_depth=0))
    best = train(cfg, tmp_path, progress=False)
    ck = load_checkpoint(best)
    assert ck.meta["train_info"]["policy"] == "dueling_dqn"
    st = _state(tmp_path)
    assert st["learner"]["optimizer"]["steps"] > 0
    # the environment model is not trained (it stays at its initialisation) ...
    torch.manual_seed(7)
    from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel
    DuelingQNetwork(), DuelingQNetwork()
    initial_env = EnvironmentModel().state_dict()
    assert all(torch.equal(initial_env[k], v) for k, v in ck.env_model.state_dict().items())
    # ... so the checkpoint serves dueling_dqn and is refused for planning
    policy = make_policy("dueling_dqn", SimConfig.for_scenario("simple"), best)
    humans = np.zeros((2, 5)) + [1, 0, 0, 0, 0.3]
    assert policy.predict(np.array([0, -4, 0, 0, 0.3, 0, 4, 1, 1.57]), humans).shape == (2,)
    with pytest.raises(ValueError, match="dueling_dqn"):
        make_policy("sg_dqn", SimConfig.for_scenario("simple"), best)
    winner, candidates = select_checkpoint(tmp_path, val_cases=2, top=1)
    assert winner.val["cases"] == 2
