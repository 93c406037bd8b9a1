"""``sg-dqn-nav sweep`` on a local Dask cluster bound to loopback, and ``table --sweep``."""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TINY = ["--set", "val_interval=2", "--set", "val_cases=2", "--set", "batch_size=16", "--set", "updates_per_episode=2",
        "--set", "parallel_envs=2", "--set", "replay_capacity=500", "--set", "target_update_episodes=2"]
#: The tables' row of a sweep trained with TINY: not the paper's training, so not the paper's row (val_* is bookkeeping)
TINY_ROW = ("sg_dqn [batch_size=16, parallel_envs=2, replay_capacity=500, target_update_episodes=2, "
            "updates_per_episode=2]")


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def _sweep(out: Path):
    return _cli("sweep", "--policies", "sg_dqn", "--scenarios", "simple", "--seeds", "7", "17", "--episodes", "2",
                "--test-cases", "3", "--select-val-cases", "2", "--select-top", "1", "--workers", "2",
                "--out", str(out), *TINY)


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s"
    first = _sweep(out)
    return out, first


def test_a_tiny_sweep_trains_evaluates_and_writes_the_manifest(tiny_sweep):
    out, proc = tiny_sweep
    assert proc.returncode == 0, proc.stderr[-3000:]
    manifest = json.loads((out / "manifest.json").read_text())
    runs = manifest["runs"]
    assert sorted(runs) == ["sg_dqn/simple/17", "sg_dqn/simple/7"]
    for key, run in runs.items():
        assert run["status"] == "done", key
        assert run["train_config"]["seed"] == int(key.split("/")[-1]) and run["train_config"]["episodes"] == 2
        assert run["test_metrics"]["cases"] == 3 and run["train_wall_time_s"] > 0
        assert Path(run["model"]).exists() and Path(run["result"]).exists()
        assert (Path(run["folder"]) / "train_state.pt").exists()
    lines = proc.stdout.splitlines()
    assert sum(line.startswith("trained sg_dqn/simple") for line in lines) == 1
    assert sum(line.startswith("evaluated sg_dqn/simple seed") for line in lines) == 2
    assert any(line.startswith(f"| {TINY_ROW} | 2 |") and "+-" in line for line in lines)


def test_a_worker_with_dasks_malloc_setting_is_named_in_the_log(tiny_sweep, monkeypatch):
    """The local cluster's workers train without MALLOC_TRIM_THRESHOLD_ (no note in the tiny sweep's log); a
    group trained where it is set (an external cluster's worker) gets a note saying what it cost."""
    from sg_dqn_nav.training.sweep import slow_worker_note

    out, proc = tiny_sweep
    marker = json.loads((out / "sg_dqn_simple" / "train_done.json").read_text())
    assert marker["malloc_trim_threshold"] is None and "MALLOC_TRIM_THRESHOLD_" not in proc.stdout
    assert slow_worker_note(marker) is None
    note = slow_worker_note(dict(marker, malloc_trim_threshold="65536"))
    assert "MALLOC_TRIM_THRESHOLD_=65536" in note and "slower" in note


def test_rerunning_the_sweep_does_no_training(tiny_sweep):
    out, first = tiny_sweep
    assert first.returncode == 0
    states = {p: p.stat().st_mtime for p in out.rglob("train_state.pt")}
    before = json.loads((out / "manifest.json").read_text())["runs"]
    again = _sweep(out)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "trained sg_dqn/simple seeds [7, 17]" in again.stdout and "(already done)" in again.stdout
    assert {p: p.stat().st_mtime for p in out.rglob("train_state.pt")} == states  # nothing retrained
    # a skipped evaluation reports the same test metrics as the fresh one did, the social metrics included
    after = json.loads((out / "manifest.json").read_text())["runs"]
    assert all("social" in run["test_metrics"] for run in before.values())
    assert {k: run["test_metrics"] for k, run in after.items()} == {k: run["test_metrics"] for k, run in before.items()}


def test_seeds_per_group_trains_each_chunk_as_its_own_task_and_resumes(tmp_path):
    out = tmp_path / "s"
    args = ("sweep", "--policies", "sg_dqn", "--scenarios", "simple", "--seeds", "7", "17", "--seeds-per-group", "1",
            "--episodes", "2", "--test-cases", "2", "--select-val-cases", "2", "--select-top", "1", "--workers", "2",
            "--out", str(out), *TINY)
    first = _cli(*args)
    assert first.returncode == 0, first.stderr[-3000:]
    trained = sorted(line.split(":")[0] for line in first.stdout.splitlines() if line.startswith("trained "))
    assert trained == ["trained sg_dqn/simple seeds [17]", "trained sg_dqn/simple seeds [7]"]
    group = out / "sg_dqn_simple"
    assert sorted(p.name for p in group.glob("train_done*.json")) == ["train_done_seeds_17.json",
                                                                      "train_done_seeds_7.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec"]["seeds_per_group"] == 1
    assert all(run["status"] == "done" and run["test_metrics"]["cases"] == 2 for run in manifest["runs"].values())
    states = {p: p.stat().st_mtime for p in out.rglob("train_state.pt")}
    again = _cli(*args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("(already done)") == 4  # two trainings, two evaluations
    assert {p: p.stat().st_mtime for p in out.rglob("train_state.pt")} == states


def test_on_one_worker_each_seed_is_evaluated_before_the_next_seed_trains(tmp_path):
    """A sweep that stops mid-way (a session's end) keeps every finished seed's test metrics: on one worker the
    evaluation of a trained seed runs before the next seed's training, not after all of them."""
    out = tmp_path / "s"
    proc = _cli("sweep", "--policies", "sg_dqn", "--scenarios", "simple", "--seeds", "7", "17", "27",
                "--seeds-per-group", "1", "--episodes", "2", "--test-cases", "2", "--select-val-cases", "2",
                "--select-top", "1", "--workers", "1", "--out", str(out), *TINY)
    assert proc.returncode == 0, proc.stderr[-3000:]
    order = [" ".join(line.split()[:3]).rstrip(":") for line in proc.stdout.splitlines()
             if line.startswith(("trained ", "evaluated "))]
    assert order == ["trained sg_dqn/simple seeds", "evaluated sg_dqn/simple seed"] * 3
    seeds = [line.split("[")[1].split("]")[0] if line.startswith("trained ") else line.split()[3]
             for line in proc.stdout.splitlines() if line.startswith(("trained ", "evaluated "))]
    assert seeds == ["7", "7", "17", "17", "27", "27"]


def test_table_from_the_sweep(tiny_sweep):
    out, _ = tiny_sweep
    proc = _cli("table", "--sweep", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "simple scenario, test cases 0..2, mean +- std over seeds" in proc.stdout
    assert "| sg_dqn (paper) | 6 | 0.996" in proc.stdout
    missing = _cli("table", "--sweep", str(out / "nowhere"))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr and "manifest.json" in missing.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_fails_cleanly(tmp_path):
    proc = _cli("sweep", "--seeds", "7", "--episodes", "1", "--out", str(tmp_path / "s"),
                "--scheduler", f"tcp://127.0.0.1:{_free_port()}", timeout=120)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert "cannot reach the Dask scheduler" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_the_local_cluster_listens_on_loopback_only():
    import psutil

    from sg_dqn_nav.training.sweep import connect

    client, cluster = connect(None, 2)
    try:
        addresses = [cluster.scheduler_address] + [w.address for w in cluster.workers.values()]
        assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
        me = psutil.Process()
        listening = [c.laddr for p in [me, *me.children(recursive=True)]
                     for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
        assert len(listening) >= 5  # scheduler, its HTTP endpoint, two workers and their nannies
        assert all(addr.ip == "127.0.0.1" for addr in listening), listening
        # Dask's MALLOC_TRIM_THRESHOLD_ would make every tensor over 128 KiB a page-faulting mmap (1.45x slower)
        assert set(client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values()) == {None}
        assert set(client.run(lambda: os.environ.get("OMP_NUM_THREADS")).values()) == {"1"}  # the rest is kept
    finally:
        client.close()
        cluster.close()


def test_an_interrupted_group_resumes_exactly_inside_the_sweep(tmp_path):
    """A group stopped after its episode-2 checkpoint (as a killed sweep leaves it) continues from there when the
    sweep runs again, and ends with the weights of an uninterrupted run."""
    import dataclasses

    import torch

    from sg_dqn_nav.training.sweep import SweepSpec, group_dir, train_group_task
    from sg_dqn_nav.training.train import train_seeds

    overrides = (("batch_size", 16), ("parallel_envs", 2), ("replay_capacity", 500), ("target_update_episodes", 2),
                 ("updates_per_episode", 2), ("val_cases", 2), ("val_interval", 2))
    spec = SweepSpec(policies=("sg_dqn",), scenarios=("simple",), seeds=(7, 17), episodes=4, overrides=overrides)
    cfg = spec.train_config("sg_dqn", "simple")
    straight = [tmp_path / "straight" / f"seed_{s}" for s in spec.seeds]
    train_seeds(cfg, list(spec.seeds), straight, progress=False)
    sweep = tmp_path / "sweep"
    outs = [group_dir(sweep, "sg_dqn", "simple") / f"seed_{s}" for s in spec.seeds]
    train_seeds(dataclasses.replace(cfg, episodes=2), list(spec.seeds), outs, progress=False)  # "interrupted"
    for out in outs:
        state = torch.load(out / "train_state.pt", weights_only=False)
        state["train_config"]["episodes"] = 4  # the sweep's run, stopped at its episode-2 checkpoint
        state["elapsed"] = 1000.0  # as if the first two episodes had taken 1000 s in an earlier process
        torch.save(state, out / "train_state.pt")
    result = train_group_task(str(sweep), "sg_dqn", "simple", list(spec.seeds), cfg.to_dict())
    assert result["resumed"] and not result["skipped"]
    # the training time counts the earlier process's too; wall_time_s is this process's part
    assert result["train_elapsed_s"] > 1000.0 > result["wall_time_s"]
    for a, b in zip(straight, outs):
        wa = torch.load(a / "last.pt", weights_only=False)["q_net"]
        wb = torch.load(b / "last.pt", weights_only=False)["q_net"]
        assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert train_group_task(str(sweep), "sg_dqn", "simple", list(spec.seeds), cfg.to_dict())["skipped"]


def _evaluate_json(path: Path, policy: str, scenario: str, success: float, nav_time: float, cases: int = 1000,
                   first_case: int = 0, **extra) -> Path:
    metrics = dict(success=success, collision=1 - success, timeout=0.0, nav_time=nav_time, disc_rate=0.02,
                   avg_return=6.0, run_time_ms=2.0, cases=cases)
    path.write_text(json.dumps(dict(metrics, policy=policy, scenario=scenario, phase="test", first_case=first_case,
                                    episodes=[], **extra)))
    return path


def test_a_training_variant_or_another_robot_is_its_own_row_after_its_method(tmp_path):
    """Result files name their model's training config (``evaluate --json``): seeds trained with the counterfactual
    recipe, with another setting, or for a unicycle robot are not averaged into the paper's row of their method
    (the same seed number in two rows is allowed); each row follows its method, its name says what differs."""
    from sg_dqn_nav.training.config import TrainConfig

    def config(**changes):
        return TrainConfig(policy="sg_dqn", **changes).to_dict()

    recipe = dict(counterfactual_actions=5, updates_per_episode=20, target_update_episodes=50)
    files = [_evaluate_json(tmp_path / "paper17.json", "sg_dqn", "simple", 0.99, 10.6, seed=17,
                            train_config=config(seed=17, val_interval=250)),  # bookkeeping is no variant
             _evaluate_json(tmp_path / "paper27.json", "sg_dqn", "simple", 0.98, 10.8, seed=27),  # an older file
             _evaluate_json(tmp_path / "cf17.json", "sg_dqn", "simple", 1.0, 10.2, seed=17,
                            train_config=config(seed=17, **recipe)),
             _evaluate_json(tmp_path / "cf27.json", "sg_dqn", "simple", 0.998, 10.4, seed=27,
                            train_config=config(seed=27, **recipe)),
             _evaluate_json(tmp_path / "tgt.json", "sg_dqn", "simple", 0.95, 11.0, seed=17,
                            train_config=config(seed=17, target_update_episodes=50)),
             _evaluate_json(tmp_path / "uni.json", "sg_dqn", "simple", 1.0, 10.65, seed=7, robot_kinematics="unicycle"),
             _evaluate_json(tmp_path / "orca.json", "orca", "simple", 0.9, 12.5, train_config=None)]
    proc = _cli("table", "--results", *map(str, files))
    assert proc.returncode == 0, proc.stderr
    rows = [line.split(" | ")[0].lstrip("| ") for line in proc.stdout.splitlines() if line.startswith("| ")]
    assert rows[1:] == ["orca", "orca (paper)", "sg_dqn", "sg_dqn (paper)", "sg_dqn + counterfactual",
                        "sg_dqn [target_update_episodes=50]", "sg_dqn unicycle"], rows
    assert "| sg_dqn | 2 | 0.985 +- 0.007 |" in proc.stdout
    assert "| sg_dqn + counterfactual | 2 | 0.999 +- 0.001 |" in proc.stdout
    assert "| sg_dqn unicycle | 1 | 1.000 |" in proc.stdout


def test_a_sweep_trained_with_overrides_is_its_own_row_beside_the_papers():
    """A sweep manifest keeps each run's train_config: runs trained with other settings than the paper's (a sweep
    given ``--set``) make their own row, in the mean table and the per-seed table, not the paper's."""
    from sg_dqn_nav.training.config import TrainConfig
    from sg_dqn_nav.training.sweep import seed_rows, sweep_rows

    def run(seed, success, **changes):
        metrics = dict(success=success, collision=1 - success, timeout=0.0, nav_time=10.5, disc_rate=0.02,
                       avg_return=6.0, run_time_ms=2.0, cases=1000)
        return {"policy": "sg_dqn", "scenario": "simple", "seed": seed, "model": f"/x/seed_{seed}/best.pt",
                "train_config": TrainConfig(policy="sg_dqn", seed=seed, episodes=2, **changes).to_dict(),
                "test_metrics": metrics}

    manifest = {"spec": {"policies": ["sg_dqn"], "scenarios": ["simple"], "test_cases": 1000},
                "runs": {"a": run(7, 1.0, learning_rate=1e-3), "b": run(7, 0.98), "c": run(17, 0.96),
                         "d": run(17, 0.99, learning_rate=1e-3)}}
    rows = {name: (mean["success"], n) for name, mean, _, n in sweep_rows(manifest, "simple")}
    assert list(rows) == ["sg_dqn", "sg_dqn [learning_rate=0.001]"]
    assert rows["sg_dqn"] == (pytest.approx(0.97), 2) and rows["sg_dqn [learning_rate=0.001]"] == (
        pytest.approx(0.995), 2)
    assert [(name, seed) for name, seed, *_ in seed_rows(manifest, "simple")] == [
        ("sg_dqn", 7), ("sg_dqn", 17), ("sg_dqn [learning_rate=0.001]", 7), ("sg_dqn [learning_rate=0.001]", 17)]


def test_table_from_evaluate_json_files_gives_mean_and_std_over_them(tmp_path):
    """Seeds trained outside a sweep: one `evaluate --json` per seed's model -> the same table."""
    files = [_evaluate_json(tmp_path / f"s{i}.json", "sg_dqn", "simple", success, nav)
             for i, (success, nav) in enumerate([(0.99, 10.0), (1.0, 11.0), (0.98, 12.0)])]
    files.append(_evaluate_json(tmp_path / "orca.json", "orca", "simple", 0.9, 12.5))
    proc = _cli("table", "--results", *map(str, files))
    assert proc.returncode == 0, proc.stderr
    assert "simple scenario, test cases 0..999, mean +- std over seeds (4 result file(s))" in proc.stdout
    assert "| sg_dqn | 3 | 0.990 +- 0.010 | 0.010 +- 0.010 | 0.000 +- 0.000 | 11.00 +- 1.00 |" in proc.stdout
    assert "| sg_dqn (paper) | 6 | 0.996" in proc.stdout
    assert "| orca | 1 | 0.900 | 0.100 |" in proc.stdout and "| orca (paper) | 1 | 0.824" in proc.stdout
    assert proc.stdout.index("| orca |") < proc.stdout.index("| sg_dqn |")  # the paper's order, not the files'


def test_table_from_results_refuses_mixed_cases_and_foreign_files(tmp_path):
    a = _evaluate_json(tmp_path / "a.json", "sg_dqn", "simple", 1.0, 10.0)
    fewer = _evaluate_json(tmp_path / "b.json", "sg_dqn", "simple", 1.0, 10.0, cases=100)
    later = _evaluate_json(tmp_path / "c.json", "sg_dqn", "simple", 1.0, 10.0, first_case=500)
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "text.json").write_text("not json")
    for files, says in [([a, fewer], "different cases"), ([later], "test cases 0..N-1"),
                        ([a, tmp_path / "list.json"], "not an `sg-dqn-nav evaluate --json` output"),
                        ([tmp_path / "text.json"], "not JSON"),
                        ([tmp_path / "absent.json"], "absent.json: cannot read"), ([tmp_path], "cannot read")]:
        proc = _cli("table", "--results", *map(str, files))
        assert proc.returncode == 2 and "Traceback" not in proc.stderr and says in proc.stderr, proc.stderr
    twice = _cli("table", "--results", str(a), str(tmp_path / "." / "a.json"))
    assert twice.returncode == 2 and "given twice" in twice.stderr, twice.stderr


def _table_rows(stdout: str) -> list[str]:
    return [line for line in stdout.splitlines() if line.startswith("| sg_dqn")]


def test_a_sweeps_seed_results_read_as_result_files_and_merge_with_others(tiny_sweep, tmp_path):
    """A sweep's seed_<N>/test_metrics.json has the `evaluate --json` layout: `table --results` gives the sweep's
    own table from them; a sweep and other files merge into one table, and a seed given twice is refused."""
    out, _ = tiny_sweep
    files = sorted(out.glob("sg_dqn_simple/seed_*/test_metrics.json"))
    assert len(files) == 2
    data = json.loads(files[0].read_text())
    assert data["policy"] == "sg_dqn" and data["phase"] == "test" and data["first_case"] == 0 and data["cases"] == 3
    assert data["seed"] in (7, 17) and data["candidates"] and "episodes" not in data
    from_sweep = _cli("table", "--sweep", str(out))
    from_files = _cli("table", "--results", *map(str, files))
    assert from_sweep.returncode == 0 and from_files.returncode == 0, from_files.stderr
    assert _table_rows(from_files.stdout) == _table_rows(from_sweep.stdout) and _table_rows(from_sweep.stdout)

    orca = _evaluate_json(tmp_path / "orca.json", "orca", "simple", 0.8, 12.0, cases=3)
    merged = _cli("table", "--sweep", str(out), "--results", str(orca))
    assert merged.returncode == 0, merged.stderr
    assert "| orca | 1 | 0.800 |" in merged.stdout and _table_rows(merged.stdout) == _table_rows(from_sweep.stdout)
    per_seed = _cli("table", "--sweep", str(out), "--results", str(orca), "--per-seed")
    assert per_seed.returncode == 0, per_seed.stderr
    seed_lines = per_seed.stdout.split("simple scenario, each seed")[1].splitlines()
    sg_lines = [line.split(" | ") for line in seed_lines if line.startswith(f"| {TINY_ROW} |")]
    assert [cells[1] for cells in sg_lines] == ["7", "17"]
    for cells in sg_lines:  # the validation score that chose the seed's checkpoint, from its result file
        seed_file = json.loads((out / "sg_dqn_simple" / f"seed_{cells[1]}" / "test_metrics.json").read_text())
        assert cells[3] == f"{seed_file['val']['success']:.3f} / {seed_file['val']['avg_return']:.3f}"
    assert any(line.startswith("| orca | - | - | - | 0.800 |") for line in seed_lines)
    twice = _cli("table", "--sweep", str(out), "--results", str(files[0]))
    assert twice.returncode == 2 and "is given twice" in twice.stderr and "Traceback" not in twice.stderr
    other_cases = _cli("table", "--sweep", str(out), "--results", str(_evaluate_json(tmp_path / "o.json", "orca",
                                                                                      "simple", 0.8, 12.0)))
    assert other_cases.returncode == 2 and "different test cases" in other_cases.stderr


def test_archive_copies_what_a_table_and_a_later_session_need(tiny_sweep, tmp_path):
    import torch

    from sg_dqn_nav.tools.curves import read_train_log, read_training_curve, training_curve

    out, _ = tiny_sweep
    dest = tmp_path / "archived"
    earlier = dest / "sg_dqn_simple" / "seed_7" / "selected_ckpt_999.pt"  # an earlier archive's other choice
    earlier.parent.mkdir(parents=True)
    earlier.write_bytes(b"old")
    proc = _cli("archive", str(out), "--to", str(dest))
    assert proc.returncode == 0, proc.stderr
    assert "2 seed(s)" in proc.stdout
    for seed in (7, 17):
        folder = dest / "sg_dqn_simple" / f"seed_{seed}"
        result = json.loads((folder / "test_metrics.json").read_text())
        assert result["seed"] == seed
        assert {"config.json", "val_log.json", result["archived_model"]} <= {p.name for p in folder.iterdir()}
        assert not list(folder.glob("train_state.pt")) and not list(folder.glob("ckpt_*.pt"))
        assert [p.name for p in folder.glob("selected_*.pt")] == [result["archived_model"]]
        # the full train log stays behind; its Fig. 4 means come along
        assert not (folder / "train_log.csv").exists()
        source_log = out / "sg_dqn_simple" / f"seed_{seed}" / "train_log.csv"
        archived, expected = read_training_curve(folder / "train_curve.csv"), training_curve(read_train_log(source_log))
        assert len(archived) == 1 and json.dumps(archived) == json.dumps(expected)  # (json: NaN equals NaN)
        ckpt = torch.load(folder / result["archived_model"], weights_only=False)
        source = torch.load(result["model"], weights_only=False)
        assert all(torch.equal(ckpt["q_net"][k], source["q_net"][k]) for k in source["q_net"])
    assert (dest / "sweep_manifest.json").exists()
    curves = _cli("curves", str(dest), "--out", str(tmp_path / "fig4"))
    assert curves.returncode == 0, curves.stderr
    assert f"simple   {TINY_ROW} seeds 7 17" in curves.stdout  # (the curve of the tiny sweep's training variant)
    assert (tmp_path / "fig4" / "fig4_training_curves_simple.png").stat().st_size > 0
    table = _cli("table", "--results", *map(str, sorted(dest.glob("*/seed_*/test_metrics.json"))))
    assert table.returncode == 0 and _table_rows(table.stdout) == _table_rows(_cli("table", "--sweep", str(out)).stdout)
    from_archive = _cli("table", "--sweep", str(dest))  # the committed archive's sweep_manifest.json
    assert from_archive.returncode == 0 and _table_rows(from_archive.stdout) == _table_rows(table.stdout)

    empty = tmp_path / "empty"
    empty.mkdir()
    manifest = json.loads((out / "manifest.json").read_text())
    for run in manifest["runs"].values():
        run["status"] = "pending"
    (empty / "manifest.json").write_text(json.dumps(manifest))
    nothing = _cli("archive", str(empty), "--to", str(tmp_path / "x"))
    assert nothing.returncode == 2 and "no seed is evaluated yet" in nothing.stderr
    assert "Traceback" not in nothing.stderr


def test_a_first_format_sweep_result_is_read_with_its_folder_naming_policy_and_seed(tmp_path):
    from sg_dqn_nav.training.sweep import read_seed_result

    metrics = dict(success=1.0, collision=0.0, timeout=0.0, nav_time=10.0, disc_rate=0.0, avg_return=6.0,
                   run_time_ms=1.0, cases=5)
    path = tmp_path / "dueling_dqn_complex" / "seed_27" / "test_metrics.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"spec": {}, "model": "m.pt", "episode": 500, "val": {}, "test": metrics}))
    data = read_seed_result(path)
    assert (data["policy"], data["scenario"], data["seed"], data["phase"], data["first_case"]) == \
        ("dueling_dqn", "complex", 27, "test", 0)
    assert data["cases"] == 5 and data["model"] == "m.pt" and "test" not in data
    stray = tmp_path / "elsewhere" / "test_metrics.json"
    stray.parent.mkdir()
    stray.write_text(path.read_text())
    with pytest.raises(ValueError, match="outside <policy>_<scenario>/seed_<N>"):
        read_seed_result(stray)


def test_merged_tables_list_scenarios_and_methods_in_the_papers_order(tmp_path):
    from sg_dqn_nav.training.sweep import manifest_from_results, merge_manifests

    files = [_evaluate_json(tmp_path / "a.json", "sg_dqn", "complex", 0.98, 12.0),
             _evaluate_json(tmp_path / "b.json", "orca", "complex", 0.75, 14.0),
             _evaluate_json(tmp_path / "c.json", "lm_sarl", "simple", 1.0, 11.0)]
    merged = merge_manifests([("files", manifest_from_results(files))])
    assert merged["spec"]["scenarios"] == ["simple", "complex"]
    assert merged["spec"]["policies"] == ["orca", "lm_sarl", "sg_dqn"]


def test_a_sweep_on_a_new_machine_takes_its_archived_seeds_and_trains_only_the_rest(tiny_sweep, tmp_path):
    """The sweep folder is gone (another machine) but its archive was committed: ``--archived`` counts the archived
    seeds as done (their test metrics in the manifest and table), trains the missing seed only, and ``archive``
    of the new folder adds that seed beside the old ones. Other settings than the archive's, or a wrong folder,
    are refused before anything trains."""
    out, _ = tiny_sweep
    dest = tmp_path / "archived"
    assert _cli("archive", str(out), "--to", str(dest)).returncode == 0
    new = tmp_path / "new_machine"
    args = ("sweep", "--policies", "sg_dqn", "--scenarios", "simple", "--seeds", "7", "17", "27", "--seeds-per-group",
            "1", "--episodes", "2", "--test-cases", "3", "--select-val-cases", "2", "--select-top", "1", "--workers",
            "1", "--out", str(new), *TINY)
    proc = _cli(*args, "--archived", str(dest))
    assert proc.returncode == 0, proc.stderr[-3000:]
    trained = [line.split(":")[0] for line in proc.stdout.splitlines() if line.startswith("trained ")]
    assert trained == ["trained sg_dqn/simple seeds [27]"]
    assert sum(line.startswith("archived sg_dqn/simple seed") for line in proc.stdout.splitlines()) == 2
    assert not (new / "sg_dqn_simple" / "seed_7").exists() and (new / "sg_dqn_simple" / "seed_27").exists()
    old_runs = json.loads((out / "manifest.json").read_text())["runs"]
    runs = json.loads((new / "manifest.json").read_text())["runs"]
    for seed in (7, 17):
        run = runs[f"sg_dqn/simple/{seed}"]
        assert run["status"] == "done" and run["test_metrics"] == old_runs[f"sg_dqn/simple/{seed}"]["test_metrics"]
        assert Path(run["model"]).parent == dest / "sg_dqn_simple" / f"seed_{seed}" and Path(run["model"]).exists()
    assert runs["sg_dqn/simple/27"]["status"] == "done" and "archived" not in runs["sg_dqn/simple/27"]
    # each seed's stack survives the archive: 7 and 17 trained as one task there, 27 alone here
    assert [runs[f"sg_dqn/simple/{seed}"]["trained_with_seeds"] for seed in (7, 17, 27)] == [[7, 17], [7, 17], [27]]
    assert runs["sg_dqn/simple/7"]["train_wall_time_s"] == old_runs["sg_dqn/simple/7"]["train_wall_time_s"] > 0
    assert runs["sg_dqn/simple/7"]["eval_wall_time_s"] == old_runs["sg_dqn/simple/7"]["eval_wall_time_s"] > 0
    assert any(line.startswith(f"| {TINY_ROW} | 3 |") for line in proc.stdout.splitlines())

    before = (dest / "sg_dqn_simple" / "seed_7" / "test_metrics.json").read_bytes()
    again = _cli("archive", str(new), "--to", str(dest))
    assert again.returncode == 0, again.stderr
    assert "1 seed(s)" in again.stdout and (dest / "sg_dqn_simple" / "seed_27" / "test_metrics.json").exists()
    assert (dest / "sg_dqn_simple" / "seed_7" / "test_metrics.json").read_bytes() == before
    seed_27 = json.loads((dest / "sg_dqn_simple" / "seed_27" / "test_metrics.json").read_text())
    assert seed_27["trained_with_seeds"] == [27]

    at = args.index("--episodes") + 1
    other = _cli(*args[:at], "3", *args[at + 1:], "--archived", str(dest))  # 3 episodes where the archive has 2
    assert other.returncode == 2 and "other settings" in other.stderr and "episodes 2 there, 3 now" in other.stderr
    missing = _cli(*args, "--archived", str(tmp_path / "typo"))
    assert missing.returncode == 1 and "no such folder" in missing.stderr  # (an OSError: the sweep exits 1)
    assert "Traceback" not in other.stderr + missing.stderr


def test_an_archived_seed_from_before_an_added_setting_counts_with_that_settings_old_value(tiny_sweep, tmp_path):
    """A seed archived before ``input_frame`` existed (its config.json lacks the key) was trained in the goal
    frame: a sweep asking for the goal frame takes it, one asking for another frame refuses it; a seed archived
    under the setting's old name ``value_input_frame`` counts as that value of ``input_frame``."""
    from sg_dqn_nav.training.sweep import SweepSpec, archived_seed

    out, _ = tiny_sweep
    dest = tmp_path / "archived"
    assert _cli("archive", str(out), "--to", str(dest)).returncode == 0
    config_path = dest / "sg_dqn_simple" / "seed_7" / "config.json"
    config = json.loads(config_path.read_text())
    del config["train"]["input_frame"]
    config_path.write_text(json.dumps(config))
    spec = SweepSpec(policies=("sg_dqn",), scenarios=("simple",), seeds=(7,), episodes=2, test_cases=3,
                     select_val_cases=2, select_top=1)
    asked = {**config["train"], "input_frame": "goal"}
    assert archived_seed(dest, "sg_dqn", "simple", 7, asked, spec)["status"] == "done"
    with pytest.raises(ValueError, match="input_frame 'goal' there, 'reference' now"):
        archived_seed(dest, "sg_dqn", "simple", 7, {**asked, "input_frame": "reference"}, spec)
    config["train"]["value_input_frame"] = "reference"  # the old name of the setting
    config_path.write_text(json.dumps(config))
    assert archived_seed(dest, "sg_dqn", "simple", 7, {**asked, "input_frame": "reference"}, spec)["status"] == "done"


#: The shipped models trained away from the paper's recipe (results/shipped_models.md): the row each one counts in.
SHIPPED_VARIANTS = {"sg_dqn_simple_unicycle": "sg_dqn unicycle + counterfactual",
                    "sg_dqn_complex": "sg_dqn + counterfactual"}  # the shipped-model rule's pick since 2026-12-25


def test_the_shipped_models_are_the_papers_training_except_the_named_variants():
    """Every shipped model's saved training config, as the tables read it: the methods' paper training (the
    dueling DQN's depth 0 and the value methods' unused planner settings are theirs, not a change), except the
    models the shipped-model rule took from a training variant, each named for its robot and its recipe."""
    import torch

    from sg_dqn_nav.training.config import training_changes, variant_label

    models = sorted((REPO / "sg_dqn_nav" / "models").glob("*.pt"))
    assert len([p for p in models if not p.stem.endswith("_unicycle")]) == 8  # 4 methods x 2 scenarios
    for path in models:
        saved = torch.load(path, map_location="cpu", weights_only=False)["train_info"]["train_config"]
        policy = saved["policy"]
        if path.stem in SHIPPED_VARIANTS:
            assert variant_label(policy, saved) == SHIPPED_VARIANTS[path.stem], path.name
        else:
            assert training_changes(saved) == {} and variant_label(policy, saved) == policy, path.name
    # a setting no recipe covers is spelled out
    saved = torch.load(models[0], map_location="cpu", weights_only=False)["train_info"]["train_config"]
    assert variant_label(saved["policy"], dict(saved, learning_rate=1e-3)) == f"{saved['policy']} [learning_rate=0.001]"


def test_the_reference_code_runs_are_named_by_their_recipes():
    """The input-frame issue's runs read as labelled groups: the reference inputs alone, every reference form (its
    51 updates named beside), and the faster learner with the forms."""
    from sg_dqn_nav.training.config import TrainConfig, variant_label

    forms = dict(input_frame="reference", activation="reference_leaky", attention_form="reference",
                 dueling_mean="batch", env_model_output="absolute", replay_sampling="shuffled")
    fast = dict(counterfactual_actions=5, updates_per_episode=20, target_update_episodes=50)

    def label(**changes):
        return variant_label("sg_dqn", TrainConfig(policy="sg_dqn", **changes).to_dict())

    assert label(input_frame="reference") == "sg_dqn + reference inputs"
    assert label(**forms, updates_per_episode=51) == "sg_dqn + reference forms [updates_per_episode=51]"
    assert label(**forms, **fast) == "sg_dqn + counterfactual + reference forms"
    assert label(**dict(forms, activation="relu")) == (
        "sg_dqn + reference inputs [attention_form=reference, dueling_mean=batch, env_model_output=absolute, "
        "replay_sampling=shuffled]")
