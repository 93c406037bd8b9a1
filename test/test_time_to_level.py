"""benchmarks/time_to_level.py (issue 41's measure): the first validation at the level that the next one keeps, its
clock, the groups' ratio, and how the validation interval (``--every``) changes the answer."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "time_to_level.py"


def _run(folder: Path, successes: list[float], cpu_per_250: float) -> Path:
    """A run folder whose validation log has these successes every 250 episodes from 0 (CPU minutes per 250)."""
    folder.mkdir(parents=True)
    log = [{"episode": 250 * i, "success": s, "nav_time": 11.0, "wall_time_s": 120.0 * i,
            "cpu_time_s": 60.0 * cpu_per_250 * i} for i, s in enumerate(successes)]
    (folder / "val_log.json").write_text(json.dumps(log))
    return folder


def _time_to_level(*args: str) -> str:
    proc = subprocess.run([sys.executable, str(SCRIPT), "--level", "0.99", *args], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_a_level_counts_when_the_next_validation_keeps_it_and_the_ratio_is_of_the_means(tmp_path):
    # slow: reaches 0.99 at 500 but drops at 750 (no), reaches again at 1000 and keeps it: 1000 episodes, 4 x 5 min
    slow = _run(tmp_path / "slow", [0.5, 0.9, 0.99, 0.97, 1.0, 0.99], cpu_per_250=5.0)
    fast = _run(tmp_path / "fast", [0.5, 1.0, 0.99, 0.9], cpu_per_250=10.0)  # 250 episodes, 10 min
    never = _run(tmp_path / "never", [0.5, 0.99, 0.98], cpu_per_250=1.0)  # reaches, never kept
    out = _time_to_level("--clock", "cpu", "--group", "paper", str(slow), "--group", "variant", str(fast))
    assert f"| paper | {slow} | 1250 | 1000 | 20.0 |" in out
    assert f"| variant | {fast} | 750 | 250 | 10.0 |" in out
    assert "paper / variant: 4.00x the episodes, 2.00x the cpu time" in out
    out = _time_to_level("--group", "paper", str(never), "--group", "variant", str(fast))
    assert f"| paper | {never} | 500 | not yet | - |" in out and "x the episodes" not in out
    # validated every 500 only: slow is at 0.99 at 500 and 1.00 at 1000 (its 750 dip unseen): 500 episodes
    out = _time_to_level("--clock", "cpu", "--every", "500", "--group", "paper", str(slow))
    assert f"| paper | {slow} | 1000 | 500 | 10.0 |" in out


def test_an_archived_run_without_clocks_in_its_log_gets_them_from_its_training_log(tmp_path):
    """A run of code that logged its clocks only in train_log.csv: ``--archive`` writes its validation log with
    both clocks from that log, and the measure reads the same from the archive as from the run."""
    run = tmp_path / "runs" / "paper" / "seed_17"
    run.mkdir(parents=True)
    (run / "val_log.json").write_text(json.dumps(
        [{"episode": 250 * i, "success": s, "nav_time": 11.0} for i, s in enumerate([0.5, 0.99, 1.0])]))
    rows = [f"{e},{e - 1},success,10.0,{2.0 * e},{0.5 * e}" for e in range(1, 501)]
    (run / "train_log.csv").write_text("episode,case_id,outcome,time,wall_time_s,cpu_time_s\n" + "\n".join(rows))
    (run / "config.json").write_text('{"train": {"seed": 17}}')
    archive = tmp_path / "archive"
    out = _time_to_level("--clock", "cpu", "--group", "paper", str(run), "--archive", str(archive))
    assert f"| paper | {run} | 500 | 250 | 2.1 |" in out  # 0.5 s x 250 episodes
    archived = archive / "paper" / "seed_17"
    log = json.loads((archived / "val_log.json").read_text())
    assert [(e.get("wall_time_s"), e.get("cpu_time_s")) for e in log] == [(None, None), (500.0, 125.0),
                                                                          (1000.0, 250.0)]
    assert json.loads((archived / "config.json").read_text()) == {"train": {"seed": 17}}
    again = _time_to_level("--clock", "cpu", "--group", "paper", str(archived))
    assert f"| paper | {archived} | 500 | 250 | 2.1 |" in again
