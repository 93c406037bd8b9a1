"""The trained models that ship with the package load by default and navigate held-out test cases."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from crowd_sim_node.config import SimConfig
from sg_dqn_nav.evaluate import evaluate
from sg_dqn_nav.methods import make_policy
from sg_dqn_nav.common.checkpoint import shipped_model

torch.set_num_threads(1)


from sg_dqn_nav.common.registry import LEARNED_POLICIES  # noqa: E402
from sg_dqn_nav.common.checkpoint import MODELS_DIR, read_checkpoint  # noqa: E402

def _shipped_file(stem: str) -> tuple[str, str, str]:
    """(policy, scenario, robot kinematics) of a models/ file stem: <policy>_<scenario>[_unicycle]."""
    kinematics = "unicycle" if stem.endswith("_unicycle") else "holonomic"
    policy, scenario = stem.removesuffix("_unicycle").rsplit("_", 1)
    return policy, scenario, kinematics


#: Every model file that ships: (policy, scenario, kinematics). SG-DQN's two holonomic ones must be there; the
#: others are checked when present (docs/results.md says which ship).
SHIPPED = sorted({_shipped_file(p.stem) for p in MODELS_DIR.glob("*.pt")})


def _sim_for(scenario: str, kinematics: str) -> SimConfig:
    """The simulator of a shipped model: its scenario, with the robot (and rotation constraint) it was trained for."""
    if kinematics == "holonomic":
        return SimConfig.for_scenario(scenario)
    data, _ = read_checkpoint(shipped_model(scenario, "sg_dqn", kinematics))
    return SimConfig.for_scenario(scenario, robot_kinematics=kinematics,
                                  rotation_constraint=data["sim_config"]["rotation_constraint"])


def test_the_sg_dqn_models_ship_and_nothing_else_is_in_the_models_folder():
    assert {("sg_dqn", "simple", "holonomic"), ("sg_dqn", "complex", "holonomic")} <= set(SHIPPED)
    for policy, scenario, _ in SHIPPED:
        assert policy in LEARNED_POLICIES and scenario in ("simple", "complex"), (policy, scenario)


@pytest.mark.parametrize("policy,scenario,kinematics", SHIPPED)
def test_shipped_model_is_small_and_self_describing(policy, scenario, kinematics):
    path = shipped_model(scenario, policy, kinematics)
    assert path.stat().st_size < 5 * 1024 * 1024
    net = make_policy(policy, _sim_for(scenario, kinematics))  # the default model of the scenario and robot
    data, _ = read_checkpoint(path)
    assert data["sim_config"]["scenario"] == scenario
    assert data["sim_config"].get("robot_kinematics", "holonomic") == kinematics
    info = data["train_info"]
    assert info.get("policy", "sg_dqn") == policy and net.name == policy
    assert info["episodes"] >= 1000 and "val" in info


@pytest.mark.parametrize("policy,scenario,kinematics", SHIPPED)
def test_shipped_models_navigate_test_cases(policy, scenario, kinematics):
    cfg = _sim_for(scenario, kinematics)
    metrics, _ = evaluate(make_policy(policy, cfg), cfg, first_case=0, cases=20, progress=False)
    assert metrics["success"] >= 0.8, metrics


#: Every seed's committed result: its test metrics with the validation that chose among seeds, beside its
#: selected checkpoint (`sg-dqn-nav archive`, results/runs/training_plan.md).
ARCHIVED_RUNS = Path(__file__).resolve().parents[1] / "results" / "runs"


def _seed_candidates(policy: str, scenario: str,
                     kinematics: str = "holonomic") -> list[tuple[float, float, int, Path | None]]:
    """(val 0..999 success, val return, seed, selected checkpoint or None) of every archived seed of a method for
    a robot (a run's test_metrics.json names its robot when it is not the paper's holonomic one)."""
    found = []
    for metrics_file in sorted(ARCHIVED_RUNS.glob("**/test_metrics.json")):
        metrics = json.loads(metrics_file.read_text())
        val = metrics.get("val")
        if (metrics.get("policy") != policy or metrics.get("scenario") != scenario
                or metrics.get("robot_kinematics", "holonomic") != kinematics or not val):
            continue  # another method or robot, or a run with no validation on record (it was never a candidate)
        assert val["cases"] == 1000, metrics_file
        checkpoints = sorted(metrics_file.parent.glob("selected_ckpt_*.pt"))
        assert len(checkpoints) <= 1, checkpoints
        found.append((val["success"], val["avg_return"], metrics["seed"], checkpoints[0] if checkpoints else None))
    return found


@pytest.mark.parametrize("policy,scenario,kinematics", SHIPPED)
def test_the_shipped_model_is_the_seed_the_shipped_model_rule_picks(policy, scenario, kinematics):
    """docs/design.md: of a method's seeds, the selected checkpoint with the highest (success, return) on
    validation cases 0..999 ships, byte for byte. Fails when a newly committed seed beats the shipped one and
    the model was not swapped, or when the models folder holds a checkpoint no archived seed selected."""
    candidates = _seed_candidates(policy, scenario, kinematics)
    # the paper's six seeds for the holonomic robot (SG-DQN simple 7: no val); the unicycle ones as they are trained
    assert len({seed for _, _, seed, _ in candidates}) >= (5 if kinematics == "holonomic" else 1), candidates
    success, avg_return, seed, checkpoint = max(candidates, key=lambda c: (c[0], c[1]))
    assert checkpoint is not None, f"seed {seed} wins ({success}, {avg_return:.3f}) but its checkpoint is not archived"
    assert shipped_model(scenario, policy, kinematics).read_bytes() == checkpoint.read_bytes(), (seed, checkpoint)


def test_shipped_model_refuses_the_other_scenario():
    with pytest.raises(ValueError, match="trained on the 'complex' scenario"):
        make_policy("sg_dqn", SimConfig.for_scenario("simple"), model=shipped_model("complex"))
