"""Fig. 4 over seeds (sg_dqn_nav.tools.curves): the running means by hand, run discovery, aggregation, the CLI."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sg_dqn_nav.tools.curves import (CURVE_COLUMNS, aggregate, find_runs, read_train_log, read_training_curve,
                               training_curve, write_training_curve)

REPO = Path(__file__).resolve().parents[1]


def _episode(episode, outcome, time, total_reward, avg_return=0.0, discomfort=0.0, epsilon=0.5):
    return dict(episode=float(episode), case_id=float(episode), outcome=outcome, time=time,
                total_reward=total_reward, avg_return=avg_return, discomfort=discomfort, epsilon=epsilon)


HISTORY = [_episode(1, "collision", 5.0, -2.0, -1.0, 0.2, 0.5),
           _episode(2, "success", 10.0, 8.0, 5.0, 0.0, 0.4),
           _episode(3, "success", 12.0, 6.0, 3.0, 0.1, 0.3),
           _episode(4, "timeout", 30.0, 0.0, 0.5, 0.3, 0.2),
           _episode(5, "collision", 7.0, -3.0, -2.0, 0.4, 0.1)]


def test_training_curve_is_the_windowed_means_by_hand():
    rows = training_curve(HISTORY, every=2, window=2)
    assert [r["episode"] for r in rows] == [2, 4, 5]  # every 2nd, and the last episode
    assert [r["window"] for r in rows] == [2, 2, 2]
    ep2, ep4, ep5 = rows
    assert (ep2["success"], ep2["collision"], ep2["timeout"]) == (0.5, 0.5, 0.0)
    assert ep2["total_reward"] == pytest.approx(3.0) and ep2["avg_return"] == pytest.approx(2.0)
    assert ep2["nav_time"] == pytest.approx(10.0)  # only the successful episode 2, not episode 1's 5 s
    assert ep2["discomfort"] == pytest.approx(0.1) and ep2["epsilon"] == pytest.approx(0.45)
    assert (ep4["success"], ep4["timeout"]) == (0.5, 0.5) and ep4["nav_time"] == pytest.approx(12.0)
    assert ep5["success"] == 0.0 and math.isnan(ep5["nav_time"])  # no success in episodes 4-5
    assert ep5["total_reward"] == pytest.approx(-1.5)
    # a window longer than the run so far averages what there is
    first = training_curve(HISTORY, every=1, window=100)[0]
    assert first["window"] == 1 and first["total_reward"] == -2.0 and math.isnan(first["nav_time"])
    assert training_curve([]) == []
    with pytest.raises(ValueError, match="positive"):
        training_curve(HISTORY, every=0)


def _run(folder: Path, policy: str, scenario: str, seed: int, history=HISTORY, full_log=True) -> Path:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"train": {"policy": policy, "scenario": scenario, "seed": seed}}))
    if full_log:
        import csv

        with open(folder / "train_log.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(history[0]))
            w.writeheader()
            w.writerows(history)
    else:
        write_training_curve(folder / "train_curve.csv", training_curve(history))
    return folder


def test_find_runs_reads_logs_and_archived_curves_and_refuses_a_seed_twice(tmp_path):
    full = _run(tmp_path / "a" / "seed_7", "lm_sarl", "simple", 7)
    _run(tmp_path / "a" / "seed_17", "lm_sarl", "simple", 17, full_log=False)
    (tmp_path / "a" / "not_a_run").mkdir()  # a folder without config.json is no run
    runs = sorted(find_runs([tmp_path / "a"]), key=lambda r: r.seed)
    assert [(r.policy, r.scenario, r.seed) for r in runs] == [("lm_sarl", "simple", 7), ("lm_sarl", "simple", 17)]
    assert json.dumps(runs[0].rows) == json.dumps(runs[1].rows) == json.dumps(training_curve(read_train_log(
        full / "train_log.csv")))
    assert [r["episode"] for r in read_training_curve(tmp_path / "a" / "seed_17" / "train_curve.csv")] == [5]

    _run(tmp_path / "b" / "again", "lm_sarl", "simple", 7)
    with pytest.raises(ValueError, match="lm_sarl simple seed 7 twice"):
        find_runs([tmp_path / "a", tmp_path / "b"])
    # --exclude drops a run folder by any component of its path; a pattern that drops nothing is refused
    kept = find_runs([tmp_path / "a", tmp_path / "b"], exclude=["again"])
    assert sorted((r.seed, r.source.name) for r in kept) == [(7, "seed_7"), (17, "seed_17")]
    kept = find_runs([tmp_path / "a", tmp_path / "b"], exclude=["a"])  # the folder a, both its seeds
    assert [(r.seed, r.source.name) for r in kept] == [(7, "again")]
    assert [r.seed for r in find_runs([tmp_path / "a"], exclude=["seed_1*"])] == [7]
    with pytest.raises(ValueError, match="--exclude agian: matches no run folder"):
        find_runs([tmp_path / "a", tmp_path / "b"], exclude=["again", "agian"])
    with pytest.raises(FileNotFoundError, match="no training run"):
        find_runs([tmp_path / "a" / "not_a_run"])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        find_runs([tmp_path / "missing"])
    bad = tmp_path / "c"
    bad.mkdir()
    (bad / "config.json").write_text(json.dumps({"sim": {}}))
    (bad / "train_log.csv").write_text("episode\n")
    with pytest.raises(ValueError, match="not a `sg-dqn-nav train` config"):
        find_runs([bad])
    (bad / "train_log.csv").unlink()
    (bad / "train_curve.csv").write_text("episode,wrong\n1,2\n")
    (bad / "config.json").write_text(json.dumps({"train": {"policy": "sg_dqn", "scenario": "simple", "seed": 1}}))
    with pytest.raises(ValueError, match="columns"):
        find_runs([bad])


def test_a_training_variant_is_its_own_curve_not_a_second_run_of_the_seed(tmp_path):
    """The same seed trained the paper's way and with the faster learner: two curves named as the tables name
    their rows, not a seed given twice."""
    _run(tmp_path / "paper" / "seed_17", "sg_dqn", "simple", 17)
    variant = _run(tmp_path / "cf" / "seed_17", "sg_dqn", "simple", 17)
    config = json.loads((variant / "config.json").read_text())
    config["train"].update(counterfactual_actions=5, updates_per_episode=20, target_update_episodes=50)
    (variant / "config.json").write_text(json.dumps(config))
    from sg_dqn_nav.training.config import variant_label

    with pytest.raises(ValueError, match="sg_dqn simple seed 17 twice"):  # named by policy alone
        find_runs([tmp_path])
    runs = find_runs([tmp_path], name=lambda train: variant_label(train["policy"], train))  # as the CLI names them
    assert sorted((r.policy, r.seed) for r in runs) == [("sg_dqn", 17), ("sg_dqn + counterfactual", 17)]
    assert sorted(aggregate(runs)) == [("simple", "sg_dqn"), ("simple", "sg_dqn + counterfactual")]


def test_aggregate_averages_seeds_on_the_episodes_all_of_them_reached(tmp_path):
    long_history = [dict(h, total_reward=h["total_reward"] + 1.0) for h in HISTORY]
    long_history += [_episode(6, "success", 9.0, 7.0)]
    for seed, history in ((7, HISTORY), (17, long_history)):
        _run(tmp_path / f"seed_{seed}", "mp_rgl", "complex", seed, [dict(h) for h in history])
    # every=100 samples the last episode only: 5 for seed 7, 6 for seed 17, so no common episode but ...
    curves = aggregate(find_runs([tmp_path]))
    assert curves[("complex", "mp_rgl")]["seeds"] == [7, 17]
    assert curves[("complex", "mp_rgl")]["episode"].size == 0
    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "curves", str(tmp_path), "--out",
                           str(tmp_path / "f")], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "no sampled episode common to all its seeds" in proc.stdout, proc.stderr
    # ... with every=1 they share episodes 1..5, and seed 17 is seed 7 plus 1 in total reward
    from sg_dqn_nav.tools.curves import RunCurve

    runs = [RunCurve("mp_rgl", "complex", 7, tmp_path, training_curve(HISTORY, every=1)),
            RunCurve("mp_rgl", "complex", 17, tmp_path, training_curve(long_history, every=1))]
    c = aggregate(runs)[("complex", "mp_rgl")]
    assert list(c["episode"]) == [1, 2, 3, 4, 5]
    base = np.array([r["total_reward"] for r in training_curve(HISTORY, every=1)])
    assert np.allclose(c["total_reward"]["mean"], base + 0.5)
    assert np.allclose(c["total_reward"]["lo"], base) and np.allclose(c["total_reward"]["hi"], base + 1.0)
    assert math.isnan(c["nav_time"]["mean"][0])  # no seed had a success by episode 1: NaN, not a warning
    assert set(CURVE_COLUMNS[2:]) <= set(c)


def test_curves_cli_draws_one_figure_per_scenario_and_reports_bad_input(tmp_path):
    _run(tmp_path / "runs" / "a", "sg_dqn", "simple", 7)
    _run(tmp_path / "runs" / "b", "dueling_dqn", "simple", 7)
    _run(tmp_path / "runs" / "c", "sg_dqn", "complex", 7)
    out = tmp_path / "fig"
    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "curves", str(tmp_path / "runs"), "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["fig4_training_curves_complex.png",
                                                    "fig4_training_curves_simple.png"]
    assert (out / "fig4_training_curves_simple.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "simple   dueling_dqn  seeds 7, episodes up to 5" in proc.stdout
    _run(tmp_path / "runs" / "d_twice", "sg_dqn", "complex", 7)  # seed 7 of sg_dqn complex again
    twice = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "curves", str(tmp_path / "runs"), "--out",
                            str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert twice.returncode != 0 and "seed 7 twice" in twice.stderr and "Traceback" not in twice.stderr
    left_out = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "curves", str(tmp_path / "runs"), "--exclude",
                               "d_*", "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert left_out.returncode == 0, left_out.stderr
    assert "complex  sg_dqn       seeds 7, episodes up to 5" in left_out.stdout
    bad = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "curves", str(tmp_path / "nowhere")],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "does not exist" in bad.stderr and "Traceback" not in bad.stderr
