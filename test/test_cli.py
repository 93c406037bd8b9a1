"""``sg-dqn-nav evaluate`` as a user runs it (a subprocess from the repo root)."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
METRIC_KEYS = ("success", "collision", "timeout", "nav_time", "disc_rate", "avg_return", "run_time_ms", "cases")


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def _evaluate(out: Path):
    return _cli("evaluate", "--policy", "orca", "--scenario", "simple", "--cases", "3", "--first-case", "0",
                "--json", str(out), "--no-progress")


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    first, second = _evaluate(d / "a" / "run.json"), _evaluate(d / "b.json")
    return (first, d / "a" / "run.json"), (second, d / "b.json")


def test_evaluate_prints_the_metrics_row_and_writes_json(two_runs):
    (proc, path), _ = two_runs
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stdout.splitlines()
    assert any("Success" in line and "Avg. Return" in line for line in lines)
    rows = [line for line in lines if line.startswith("| orca")]
    assert len(rows) == 1
    data = json.loads(path.read_text())
    for key in METRIC_KEYS:
        assert key in data, key
    assert data["cases"] == 3
    assert data["success"] + data["collision"] + data["timeout"] == pytest.approx(1.0)
    assert data["run_time_ms"] > 0
    assert data["train_config"] is None  # ORCA is not trained
    episodes = data["episodes"]
    assert [e["case_id"] for e in episodes] == [0, 1, 2]
    for e in episodes:
        assert e["outcome"] in ("success", "collision", "timeout")
        assert len(e["rewards"]) == len(e["decision_ms"]) == round(e["time"] / 0.25)
    # The printed row shows the JSON's numbers.
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[1] == f"{data['success']:.3f}" and cells[6] == f"{data['avg_return']:.3f}"


def test_evaluate_twice_gives_identical_metrics_except_run_time(two_runs):
    (p1, path1), (p2, path2) = two_runs
    assert p1.returncode == 0 and p2.returncode == 0, p1.stderr + p2.stderr
    a, b = json.loads(path1.read_text()), json.loads(path2.read_text())
    for key in METRIC_KEYS:
        if key != "run_time_ms":
            assert a[key] == b[key], key
    strip = lambda eps: [{k: v for k, v in e.items() if k != "decision_ms"} for e in eps]  # noqa: E731
    assert strip(a["episodes"]) == strip(b["episodes"])


@pytest.mark.parametrize("args, message", [
    (["evaluate", "--policy", "orca", "--cases", "0"], "must be >= 1"),
    (["evaluate", "--policy", "orca", "--first-case", "-1"], "must be >= 0"),
    (["evaluate", "--policy", "orca", "--cases", "three"], "invalid"),
    (["evaluate", "--policy", "teleport", "--cases", "1", "--no-progress"], "unknown policy 'teleport'"),
    (["evaluate", "--policy", "orca", "--scenario", "dense"], "invalid choice"),
    (["evaluate", "--policy", "orca", "--model", "x.pt", "--cases", "1", "--no-progress"], "takes no --model"),
    (["evaluate"], "--policy"),
    (["orca", "--case", "x.json", "--steps", "-2"], "must be >= 0"),
    (["evaluate", "--policy", "orca", "--sim", "walls=3"], "--sim expects KEY=VALUE"),
    (["evaluate", "--policy", "orca", "--sim", "regoal_steps=two"], "needs an int"),
    (["table", "--sim", "timeout_rule=never"], "timeout_rule must be one of"),
], ids=["cases-0", "first-case-negative", "cases-not-int", "unknown-policy", "unknown-scenario",
        "orca-with-model", "missing-policy", "negative-steps", "sim-unknown-key", "sim-bad-type", "sim-bad-value"])
def test_bad_arguments_exit_non_zero_with_a_clear_message(args, message):
    proc = _cli(*args, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert message in proc.stderr, proc.stderr


def test_select_revalidates_the_checkpoints_of_a_run_and_copies_the_winner(tmp_path: Path):
    run = tmp_path / "run"
    proc = _cli("train", "--scenario", "simple", "--seed", "1", "--out", str(run), "--episodes", "2",
                "--set", "val_interval=1", "--set", "target_update_episodes=1", "--set", "val_cases=2",
                "--set", "batch_size=8", "--set", "updates_per_episode=2", "--set", "replay_capacity=200",
                "--set", "parallel_envs=1", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    proc = _cli("select", str(run), "--val-cases", "3", "--top", "2", "--copy-to", str(tmp_path / "chosen.pt"),
                "--json", str(tmp_path / "select.json"))
    assert proc.returncode == 0, proc.stderr
    assert "re-validated on validation cases 0..2" in proc.stdout
    assert proc.stdout.count("| episode ") == 2
    chosen = proc.stdout.split("selected: ")[1].split(" (episode")[0]
    assert (tmp_path / "chosen.pt").read_bytes() == Path(chosen).read_bytes()
    brief = json.loads((tmp_path / "select.json").read_text())
    assert brief["selected"] == chosen and chosen.endswith(f"ckpt_{brief['selected_episode']}.pt")
    assert [c["episode"] for c in brief["candidates"]] == sorted(c["episode"] for c in brief["candidates"])
    best = max(brief["candidates"], key=lambda c: (c["val"]["success"], c["val"]["avg_return"], c["episode"]))
    assert brief["selected_episode"] == best["episode"] and brief["val"] == best["val"]
    assert brief["val"]["cases"] == 3
    empty = _cli("select", str(tmp_path / "nothing"))
    assert empty.returncode != 0 and "Traceback" not in empty.stderr
    assert "holds no ckpt_<episode>.pt" in empty.stderr and "group" not in empty.stderr
    group = tmp_path / "group"
    (group / "seed_17").mkdir(parents=True)
    shutil.copy(chosen, group / "seed_17" / Path(chosen).name)
    wrong = _cli("select", str(group))  # the group folder of `train --seeds`, not a seed's run
    assert wrong.returncode != 0 and "Traceback" not in wrong.stderr
    assert "`train --seeds` group: select one of its runs (seed_17)" in wrong.stderr


def test_sim_overrides_build_the_scenario_config_with_nested_fields():
    from crowd_sim_node.config import SimConfig
    from crowd_sim_node.config import sim_config_with as _sim_config  # what --sim parses with

    cfg = _sim_config("complex", ["timeout_rule=time_limit", "regoal_resets_velocity=false", "reward.goal_radius=0.2",
                                  "orca.time_horizon=3", "regoal_steps=3"])
    assert cfg.scenario == "complex" and cfg.human_num == 10
    assert (cfg.timeout_rule, cfg.regoal_resets_velocity, cfg.regoal_steps) == ("time_limit", False, 3)
    assert cfg.reward.goal_radius == 0.2 and cfg.orca.time_horizon == 3.0 and cfg.max_steps == 120
    assert _sim_config("simple", []) == SimConfig.for_scenario("simple")


def test_flags_come_from_the_settings_classes(monkeypatch):
    """One schema: a flag's default and help are its dataclass field's, a value the class refuses is an
    argparse error with the class's message, and a changed default reaches the flag without touching the CLI."""
    import dataclasses

    from sg_dqn_nav import cli
    from sg_dqn_nav.schema import field_docs
    from sg_dqn_nav.common.settings import PlannerConfig
    from sg_dqn_nav.training.config import TrainConfig

    parser = cli.build_parser()
    assert parser.parse_args(["evaluate", "--policy", "orca"]).planning_width is None  # make_policy's default
    assert parser.parse_args(["evaluate", "--policy", "sg_dqn", "--planning-width", "4"]).planning_width == 4
    assert parser.parse_args(["train", "--out", "x", "--parallel-envs", "2"]).parallel_envs == 2
    subparsers = next(a for a in parser._actions if a.dest == "command").choices
    helps = {a.dest: a.help for a in subparsers["evaluate"]._actions} | {
        a.dest: a.help for a in subparsers["train"]._actions}
    assert field_docs(PlannerConfig)["width"] in helps["planning_width"]
    assert "Default 10." in helps["planning_width"]
    assert field_docs(TrainConfig)["episodes"] in helps["episodes"] and "Default 10000." in helps["episodes"]
    for argv, message in ((["evaluate", "--policy", "sg_dqn", "--planning-width", "0"], "width >= 1"),
                          (["evaluate", "--policy", "sg_dqn", "--planning-width", "x"], "needs an int, got 'x'"),
                          (["train", "--out", "x", "--episodes", "0"], "episodes must be >= 1, got 0")):
        proc = _cli(*argv)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr

    @dataclasses.dataclass(frozen=True)
    class Wider(PlannerConfig):
        width: int = 6
        """Planning width k (paper: 10)."""

    monkeypatch.setattr(cli, "PlannerConfig", Wider)
    assert "Default 6." in next(a.help for a in next(a for a in cli.build_parser()._actions
                                                      if a.dest == "command").choices["evaluate"]._actions
                                if a.dest == "planning_width")


def test_value_baselines_refuse_planning_flags_and_sg_dqn_takes_the_planner_default():
    from crowd_sim_node.config import SimConfig
    from sg_dqn_nav.methods import make_policy
    from sg_dqn_nav.common.settings import PlannerConfig

    cfg = SimConfig.for_scenario("simple")
    assert make_policy("sg_dqn", cfg).planner.cfg.width == PlannerConfig.width
    assert make_policy("lm_sarl", cfg, planning_width=PlannerConfig.width) is not None  # the node passes its default
    with pytest.raises(ValueError, match="takes no --planning-depth / --planning-width"):
        make_policy("lm_sarl", cfg, planning_width=3)


def test_a_reader_that_goes_away_ends_the_command_quietly(two_runs):
    """`sg-dqn-nav table --results ... | head -1`: the pipe closes before the output is written."""
    (_, path), _ = two_runs
    proc = subprocess.Popen([sys.executable, "-m", "sg_dqn_nav.cli", "table", "--results", str(path)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the first byte
    stderr = proc.stderr.read()
    assert proc.wait(timeout=120) == 1
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr


def test_a_unicycle_table_labels_its_rows_and_compares_with_sg_d3qns_log(tmp_path: Path):
    from sg_dqn_nav.training.config import TrainConfig
    from sg_dqn_nav.training.train import train

    model = train(TrainConfig(robot_kinematics="unicycle", episodes=2, val_interval=2, val_cases=2, batch_size=8,
                              updates_per_episode=2, parallel_envs=2), tmp_path / "uni", progress=False)
    out = _cli("table", "--sim", "robot_kinematics=unicycle", "--policies", "sg_dqn", "--model", str(model),
               "--cases", "2", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "unicycle robot (rotation within +-3.142 rad a step)" in out.stdout
    assert "| sg_dqn unicycle " in out.stdout and "SG-D3QN's unicycle log" in out.stdout
    assert "| sg_dqn (SG-D3QN log) | 0.999" in out.stdout and "(paper)" not in out.stdout
    # the holonomic table of the same model is refused: the model was trained for the other robot
    refused = _cli("table", "--policies", "sg_dqn", "--model", str(model), "--cases", "2", "--no-progress")
    assert refused.returncode != 0 and "unicycle" in refused.stderr and "Traceback" not in refused.stderr
