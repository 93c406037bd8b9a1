"""The crowd model against the RVO2 reference trajectories (shared/reference/orca_cases, 'centralized')."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crowd_sim_node.orca import CentralizedOrca, preferred_velocity
from crowd_sim_node.config import OrcaConfig
from crowd_sim_node.orca_cases import load_case, replay_case
from crowd_sim_node.reference_data import reference_dir, require_reference_dir

REPO = Path(__file__).resolve().parents[1]


CASES_DIR = reference_dir("orca_cases")
CASES = sorted(CASES_DIR.glob("*.json")) if CASES_DIR else []


def _max_dev(positions, reference):
    p, r = np.asarray(positions, float), np.asarray(reference, float)
    assert p.shape == r.shape
    return float(np.linalg.norm(p - r, axis=-1).max())


def test_reference_cases_are_present():
    require_reference_dir("orca_cases")  # a clear message when shared/ is missing
    assert len(CASES) >= 9, [c.name for c in CASES]


@pytest.mark.parametrize("path", CASES, ids=[c.stem for c in CASES])
def test_replay_stays_within_tolerance_of_centralized_rvo2(path):
    case = load_case(path)
    ref = case["reference"]["centralized"]
    tol = case["tolerance"]["centralized"]["closed_loop_max_pos_dev"]
    out = replay_case(case)
    steps = case["steps"]
    assert len(out["positions"]) == len(ref["positions"]) == steps + 1
    np.testing.assert_array_equal(out["positions"][0], ref["positions"][0])
    per_step = [_max_dev(p, r) for p, r in zip(out["positions"], ref["positions"])]
    assert max(per_step) <= tol, f"max deviation {max(per_step):.2e} m at step {int(np.argmax(per_step))}"
    # Velocities too (they decide the positions); RVO2 is float32, so a loose bound.
    assert _max_dev(out["velocities"][1:], ref["velocities"][1:]) <= 10 * tol


def test_symmetric_head_on_case_stays_exactly_symmetric():
    path = next((c for c in CASES if "headon_symmetric" in c.name), None)
    if path is None:
        pytest.skip("no symmetric head-on reference case")
    out = np.array(replay_case(load_case(path))["positions"])
    np.testing.assert_array_equal(out[:, :, 1], 0.0)  # y stays exactly 0: the ORCA deadlock
    gap = abs(out[-1, 0, 0] - out[-1, 1, 0])
    assert 1.0 < gap < 2.5  # they stall apart instead of passing


def test_replay_with_fewer_steps_is_a_prefix():
    case = load_case(CASES[0]) if CASES else pytest.skip("no reference cases")
    full, short = replay_case(case), replay_case(case, steps=5)
    assert len(short["positions"]) == 6
    assert short["positions"] == full["positions"][:6]


def test_bad_case_files_are_rejected_with_value_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_case(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something/2"}))
    with pytest.raises(ValueError, match="not an orca-case/1"):
        load_case(tmp_path / "other.json")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        load_case(tmp_path / "broken.json")
    if CASES:
        case = load_case(CASES[0])
        case["scenario"]["params"]["safety_space"] = 0.2
        with pytest.raises(ValueError, match="safety_space"):
            replay_case(case)


def test_preferred_velocity_is_unit_far_from_the_goal_and_raw_inside_1m():
    pos = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    goal = np.array([[3.0, 4.0], [0.3, -0.4], [1.0, 1.0]])
    np.testing.assert_allclose(preferred_velocity(pos, goal), [[0.6, 0.8], [0.3, -0.4], [0.0, 0.0]])


def test_orca_lone_agent_walks_to_its_goal_at_max_speed():
    model = CentralizedOrca(OrcaConfig(), 0.25)
    v = model.step(np.array([[0.0, 0.0]]), np.zeros((1, 2)), np.array([[5.0, 0.0]]), np.array([0.3]))
    np.testing.assert_allclose(v, [[1.0, 0.0]], atol=1e-6)
    assert model.step(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)).shape == (0, 2)


def test_cli_orca_prints_the_replayed_positions():
    path = sorted(require_reference_dir("orca_cases").glob("*.json"))[0]
    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "orca", "--case", str(path), "--steps", "40"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    case = load_case(path)
    assert len(out["positions"]) == 41
    assert _max_dev(out["positions"], case["reference"]["centralized"]["positions"]) <= \
        case["tolerance"]["centralized"]["closed_loop_max_pos_dev"]


def test_cli_orca_reports_a_bad_case_file_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "orca", "--case", str(tmp_path / "nope.json")],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert "nope.json" in proc.stderr


def _good_case() -> dict:
    return json.loads(sorted(require_reference_dir("orca_cases").glob("*.json"))[0].read_text())


def _broken(edit):
    case = _good_case()
    edit(case)
    return case


@pytest.mark.parametrize("content, message", [
    ([1, 2, 3], "top level is a JSON list"),
    ({"format": "orca-case/1"}, "not an orca-case/1 file"),
    (_broken(lambda c: c["scenario"].pop("params")), "scenario.params must be an object"),
    (_broken(lambda c: c["scenario"]["params"].pop("time_step")), "finite numbers for \\['time_step'\\]"),
    (_broken(lambda c: c["scenario"]["params"].update(time_step=0)), "time_step must be > 0"),
    (_broken(lambda c: c["scenario"].update(agents=[])), "non-empty list of agents"),
    (_broken(lambda c: c["scenario"]["agents"][1].update(goal=[1.0])), "agents\\[1\\].goal must be \\[x, y\\]"),
    (_broken(lambda c: c["scenario"]["agents"][0].update(radius=-1)), "radius must be a positive number"),
    (_broken(lambda c: c.update(steps="many")), "'steps' must be a non-negative integer"),
], ids=["array", "no-scenario", "no-params", "missing-param", "zero-step", "no-agents", "bad-goal", "bad-radius",
        "bad-steps"])
def test_malformed_case_files_are_refused_with_the_reason(tmp_path, content, message):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(content))
    with pytest.raises(ValueError, match=message):
        load_case(path)
    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.cli", "orca", "--case", str(path)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "case.json" in proc.stderr
