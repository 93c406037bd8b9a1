"""``sg-dqn-nav render``: an episode as a GIF, one step as a PNG, SG-DQN's attention on the humans."""
import numpy as np
import pytest
from PIL import Image

from sg_dqn_nav.cli import main as cli_main
from sg_dqn_nav.tools.render import frames_from_policy, write


def test_an_orca_episode_becomes_a_gif_with_one_frame_per_state(tmp_path):
    frames = frames_from_policy("orca", "simple", "test", 2)
    out = write(frames, tmp_path / "ep.gif")
    with Image.open(out) as gif:
        assert gif.n_frames == len(frames.states) > 10
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert last.shape[2] == 3 and len(np.unique(last.reshape(-1, 3), axis=0)) > 10
    assert all(a is None for a in frames.attention)  # ORCA has no attention


def test_sg_dqn_frames_carry_its_attention_and_a_step_is_a_png(tmp_path):
    frames = frames_from_policy("sg_dqn", "complex", "test", 3)
    weights = frames.attention[5]
    assert weights.shape == (10,) and np.all(weights >= 0) and 0 < weights.sum() <= 1.0 + 1e-6
    assert cli_main(["render", "--policy", "sg_dqn", "--scenario", "complex", "--case", "3", "--step", "5",
                     "--out", str(tmp_path / "step5.png")]) == 0
    with Image.open(tmp_path / "step5.png") as png:
        assert png.size[0] >= 300


@pytest.mark.parametrize("args, message", [
    (["render", "--out", "x.gif"], "either --bag"),
    (["render", "--policy", "orca", "--bag", "b", "--out", "x.gif"], "either --bag"),
    (["render", "--policy", "orca", "--step", "999", "--out", "x.png"], "outside the episode"),
    (["render", "--policy", "orca", "--out", "x.mp4"], "must end in .gif"),
    (["render", "--bag", "no_such_bag", "--out", "x.gif"], "no_such_bag"),
])
def test_bad_render_requests_exit_2_with_a_message(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_main(args) == 2
    assert message in capsys.readouterr().err


def test_the_paper_figures_are_regenerated(tmp_path):
    import csv

    from sg_dqn_nav.tools.figures import make_figures

    run = tmp_path / "run"
    run.mkdir()
    rows = [{"episode": k, "case_id": k - 1, "outcome": "success" if k % 3 else "collision", "time": 10.0 + k % 4,
             "total_reward": float(k), "avg_return": k / 10, "discomfort": 0.01, "epsilon": 0.5, "q_loss": 0.1,
             "model_loss": 0.2, "wall_time_s": float(k)} for k in range(1, 31)]
    with open(run / "train_log.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    paths = make_figures(tmp_path / "figs", scenario="simple", case=2, attention_step=4, runs=[str(run)])
    names = sorted(p.name for p in paths)
    assert names == ["fig5_trajectories_simple_case2.png", "fig6_attention_simple_case2_t4.png",
                     "training_curves_run.png"]
    for p in paths:
        with Image.open(p) as image:
            assert image.size[0] >= 400 and len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 10
