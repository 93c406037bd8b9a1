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

#: Every model file that ships: (policy, scenario). SG-DQN's two must be there; the baselines' are checked
#: when present (docs/results.md says which ship).
SHIPPED = sorted({tuple(p.stem.rsplit("_", 1)) for p in MODELS_DIR.glob("*.pt")})


def test_the_sg_dqn_models_ship_and_nothing_else_is_in_the_models_folder():
    assert {("sg_dqn", "simple"), ("sg_dqn", "complex")} <= set(SHIPPED)
    for policy, scenario in SHIPPED:
        assert policy in LEARNED_POLICIES and scenario in ("simple", "complex"), (policy, scenario)


@pytest.mark.parametrize("policy,scenario", SHIPPED)
def test_shipped_model_is_small_and_self_describing(policy, scenario):
    path = shipped_model(scenario, policy)
    assert path.stat().st_size < 5 * 1024 * 1024
    net = make_policy(policy, SimConfig.for_scenario(scenario))  # the default model of the scenario
    data, _ = read_checkpoint(path)
    assert data["sim_config"]["scenario"] == scenario
    info = data["train_info"]
    assert info.get("policy", "sg_dqn") == policy and net.name == policy
    assert info["episodes"] >= 1000 and "val" in info


@pytest.mark.parametrize("policy,scenario", SHIPPED)
def test_shipped_models_navigate_test_cases(policy, scenario):
    cfg = SimConfig.for_scenario(scenario)
    metrics, _ = evaluate(make_policy(policy, cfg), cfg, first_case=0, cases=20, progress=False)
    assert metrics["success"] >= 0.8, metrics


#: Every seed's committed result: its test metrics with the validation that chose among seeds, beside its
#: selected checkpoint (`sg-dqn-nav archive`, results/runs/training_plan.md).
ARCHIVED_RUNS = Path(__file__).resolve().parents[1] / "results" / "runs"


def _seed_candidates(policy: str, scenario: str) -> list[tuple[float, float, int, Path | None]]:
    """(val 0..999 success, val return, seed, selected checkpoint or None) of every archived seed of a method."""
    found = []
    for metrics_file in sorted(ARCHIVED_RUNS.glob("**/test_metrics.json")):
        metrics = json.loads(metrics_file.read_text())
        val = metrics.get("val")
        if metrics.get("policy") != policy or metrics.get("scenario") != scenario or not val:
            continue  # another method, or a run with no validation on record (it was never a candidate)
        assert val["cases"] == 1000, metrics_file
        checkpoints = sorted(metrics_file.parent.glob("selected_ckpt_*.pt"))
        assert len(checkpoints) <= 1, checkpoints
        found.append((val["success"], val["avg_return"], metrics["seed"], checkpoints[0] if checkpoints else None))
    return found


@pytest.mark.parametrize("policy,scenario", SHIPPED)
def test_the_shipped_model_is_the_seed_the_shipped_model_rule_picks(policy, scenario):
    """docs/design.md: of a method's seeds, the selected checkpoint with the highest (success, return) on
    validation cases 0..999 ships, byte for byte. Fails when a newly committed seed beats the shipped one and
    the model was not swapped, or when the models folder holds a checkpoint no archived seed selected."""
    candidates = _seed_candidates(policy, scenario)
    assert len({seed for _, _, seed, _ in candidates}) >= 5, candidates  # the paper's six (SG-DQN simple 7: no val)
    success, avg_return, seed, checkpoint = max(candidates, key=lambda c: (c[0], c[1]))
    assert checkpoint is not None, f"seed {seed} wins ({success}, {avg_return:.3f}) but its checkpoint is not archived"
    assert shipped_model(scenario, policy).read_bytes() == checkpoint.read_bytes(), (seed, checkpoint)


def test_shipped_model_refuses_the_other_scenario():
    with pytest.raises(ValueError, match="trained on the 'complex' scenario"):
        make_policy("sg_dqn", SimConfig.for_scenario("simple"), model=shipped_model("complex"))
