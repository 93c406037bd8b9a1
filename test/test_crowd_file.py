"""Crowd files (a user's own starting crowds) and ``sg-dqn-nav evaluate --crowd FILE``."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crowd_sim_node.config import SimConfig
from crowd_sim_node.crowd_file import load_crowd_file, parse_crowds
from crowd_sim_node.env import CrowdSim
from crowd_sim_node.reference_data import require_reference_dir
from sg_dqn_nav.evaluate import evaluate, run_crowd_episode, run_episode
from sg_dqn_nav.methods.orca import OrcaPolicy

REPO = Path(__file__).resolve().parents[1]
SIMPLE = SimConfig.for_scenario("simple")


def _case_crowd(case_id: int) -> list[list[float]]:
    sim = CrowdSim(SIMPLE)
    obs = sim.reset("test", case_id)
    return np.hstack([obs.humans[:, 0:2], sim.human_goals]).tolist()


def test_the_layouts_parse_to_the_same_crowd(tmp_path):
    rows = _case_crowd(3)
    one = {"humans": rows, "robot_start": [0, -4], "robot_goal": [0.0, 4.0], "seed": 5}
    (tmp_path / "a.json").write_text(json.dumps(one))
    (tmp_path / "b.yaml").write_text(f"humans: {json.dumps(rows)}\nseed: 5\n")
    (tmp_path / "c.json").write_text(json.dumps(rows))
    (tmp_path / "d.yml").write_text(f"crowds:\n  - humans: {json.dumps(rows)}\n  - humans: []\n")
    a, b, c, d = (load_crowd_file(tmp_path / n) for n in ("a.json", "b.yaml", "c.json", "d.yml"))
    for specs in (a, b, c):
        assert len(specs) == 1
        np.testing.assert_array_equal(specs[0].humans, rows)
    assert a[0].seed == b[0].seed == 5 and c[0].seed == 0
    assert a[0].robot_start == (0.0, -4.0) and b[0].robot_start is None
    assert len(d) == 2 and d[1].humans.shape == (0, 4) and d[1].seed == 1
    ref = load_crowd_file(require_reference_dir("ref_episodes") / "simple_cases000-049.json")
    assert len(ref) == 50 and ref[0].humans.shape == (5, 4)


@pytest.mark.parametrize("content, suffix, message", [
    ("{", ".json", "not valid JSON"),
    ("humans: [1, 2", ".yaml", "not valid YAML"),
    ('{"seed": 1}', ".json", "missing 'humans'"),
    ('{"people": []}', ".json", "unknown keys \\['people'\\]"),
    ('{"humans": [[1, 2, 3]]}', ".json", r"shape \(1, 3\)"),
    ('{"humans": [[1, 2, "x", 4]]}', ".json", "numbers"),
    ('{"humans": [[1, 2, 3, 4]], "seed": -3}', ".json", "non-negative integer"),
    ('{"humans": [[1, 2, 3, 4]], "robot_goal": [1]}', ".json", "robot_goal"),
    ('{"humans": [[1, 2, 3, 4]], "speed": 2}', ".json", "unknown keys"),
    ('{"crowds": []}', ".json", "no crowd found"),
    ('"hello"', ".json", "no crowd found"),
])
def test_malformed_crowd_files_are_refused_with_the_file_name(tmp_path, content, suffix, message):
    path = tmp_path / f"crowd{suffix}"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as err:
        load_crowd_file(path)
    assert str(path) in str(err.value)


def test_a_crowd_run_equals_the_case_it_was_copied_from_until_the_first_new_goal():
    # Same crowd, same policy: the same trajectory, except that later new goals use the crowd's own stream.
    policy = OrcaPolicy()
    traj_case, traj_crowd = [], []
    run_episode(CrowdSim(SIMPLE), policy, "test", 3, traj_case)

    spec = parse_crowds({"humans": _case_crowd(3)})[0]
    run_crowd_episode(CrowdSim(SIMPLE), policy, spec, 0, traj_crowd)
    same = 0
    for (ra, ha), (rb, hb) in zip(traj_case, traj_crowd):
        if not (np.array_equal(ra, rb) and np.array_equal(ha, hb)):
            break
        same += 1
    assert same >= 10


def test_evaluate_runs_every_crowd_and_is_reproducible():
    crowds = parse_crowds({"crowds": [{"humans": _case_crowd(c)} for c in (0, 1, 2)]})
    m1, r1 = evaluate(OrcaPolicy(), SIMPLE, crowds=crowds, progress=False)
    m2, r2 = evaluate(OrcaPolicy(), SIMPLE, crowds=crowds, progress=False)
    assert m1["cases"] == 3 and [r.case_id for r in r1] == [0, 1, 2]
    assert [(r.outcome, r.rewards) for r in r1] == [(r.outcome, r.rewards) for r in r2]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_evaluate_crowd_command(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("crowds:\n" + "".join(f"  - humans: {json.dumps(_case_crowd(c))}\n" for c in (4, 5)))
    out = tmp_path / "out.json"
    proc = _cli("evaluate", "--policy", "sg_dqn", "--crowd", str(path), "--json", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert f"2 crowd(s) from {path}" in proc.stdout and "| sg_dqn" in proc.stdout
    data = json.loads(out.read_text())
    assert data["cases"] == 2 and data["crowd_file"] == str(path) and len(data["episodes"]) == 2
    # the shipped model's training config, which the tables name the row by (a paper-trained SG-DQN: 'sg_dqn')
    from sg_dqn_nav.training.config import variant_label

    assert data["train_config"]["policy"] == "sg_dqn" and data["robot_kinematics"] == "holonomic"
    assert variant_label("sg_dqn", data["train_config"]) == "sg_dqn"


@pytest.mark.parametrize("content, message", [(None, "No such file"), ("humans: 3", "'humans' must be")])
def test_evaluate_crowd_with_a_bad_file_exits_2_with_a_message(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    if content is not None:
        path.write_text(content)
    proc = _cli("evaluate", "--policy", "orca", "--crowd", str(path), "--no-progress")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert message in proc.stderr, proc.stderr
