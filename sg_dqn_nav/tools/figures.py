"""``sg-dqn-nav figures``: the paper's figures, regenerated from the shipped models.

- Fig. 5: the trajectories of the paper's methods (ORCA, LM-SARL, MP-RGL-Onestep, dueling DQN, SG-DQN: those with a
  shipped model for the scenario) on the same test case, positions stamped with the time every ``stamp_every_s``
  seconds (``fig5_trajectories_<scenario>_case<N>.png``).
- Fig. 6: the attention weights of one SG-DQN decision, humans coloured by weight
  (``fig6_attention_<scenario>_case<N>_t<step>.png``).
- Fig. 4 (training curves) from training runs' logs, when ``runs`` are given (``training_curves_<run>.png``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig



def fig5_policies(scenario: str) -> tuple[str, ...]:
    """The paper's methods that can run in ``scenario`` here: ORCA and every learned one with a shipped model."""
    from ..common.checkpoint import shipped_model
    from ..common.registry import METHODS

    def shipped(name: str) -> bool:
        try:
            shipped_model(scenario, name)
        except FileNotFoundError:
            return False
        return True

    return tuple(n for n, m in METHODS.items() if not m.learned or shipped(n))


def fig5_trajectories(episodes: dict, scenario: str, case: int, out: Path, stamp_every_s: float = 3.0) -> Path:
    """One panel per policy (``episodes``: policy name -> its EpisodeFrames on this case, in panel order): robot
    (thick) and human trails, a time stamp every few seconds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..common.registry import METHOD_LABELS

    cfg = SimConfig.for_scenario(scenario)
    fig, axes = plt.subplots(1, len(episodes), figsize=(5 * len(episodes), 5.8), squeeze=False)
    axes = axes[0]
    every = max(1, int(round(stamp_every_s / cfg.time_step)))
    lim = max(cfg.circle_radius + 1.5, cfg.square_width / 2 + 1.0)
    for ax, name in zip(axes, episodes):
        frames = episodes[name]
        robot = np.array([s.robot[0:2] for s in frames.states])
        humans = np.array([s.humans[:, 0:2] for s in frames.states])  # (T, N, 2)
        colors = plt.cm.tab10(np.arange(humans.shape[1]) % 10)
        for i in range(humans.shape[1]):
            ax.plot(humans[:, i, 0], humans[:, i, 1], color=colors[i], lw=1, alpha=0.7)
        ax.plot(robot[:, 0], robot[:, 1], color="goldenrod", lw=2.5)
        for t in range(0, len(frames.states), every):
            label = f"{t * cfg.time_step:.0f}"
            ax.add_patch(plt.Circle(robot[t], cfg.robot_radius, color="gold", alpha=0.9))
            ax.annotate(label, robot[t], ha="center", va="center", fontsize=7)
            for i in range(humans.shape[1]):
                ax.add_patch(plt.Circle(humans[t, i], cfg.human_radius, fill=False, color=colors[i], lw=1))
                ax.annotate(label, humans[t, i], ha="center", va="center", fontsize=6, color=colors[i])
        ax.plot(*frames.states[0].robot[5:7], marker="*", color="red", ms=14)
        end = len(frames.states) - 1
        ax.set_title(f"{METHOD_LABELS.get(name, name)}: {frames.outcome} at {end * cfg.time_step:.2f} s", fontsize=10)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    fig.suptitle(f"{scenario} scenario, test case {case}: positions every {stamp_every_s:g} s (numbers: time, s)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    path = out / f"fig5_trajectories_{scenario}_case{case}.png"
    fig.savefig(path, dpi=90, bbox_inches="tight")  # (tight_layout alone clipped the x labels)
    plt.close(fig)
    return path


def fig6_attention(frames, scenario: str, case: int, step: int, out: Path) -> Path:
    """One SG-DQN decision (``frames``: its episode on test case ``case``; step ``step``) with the humans
    coloured by attention."""
    from PIL import Image

    from .render import draw

    step = min(step, len(frames.states) - 1)
    path = out / f"fig6_attention_{scenario}_case{case}_t{step}.png"
    Image.fromarray(draw(frames, step)).save(path)
    return path


def training_curves(run: Path, out: Path) -> Path:
    """Fig. 4 from a training run's ``train_log.csv``."""
    from .curves import plot_training_curves, read_train_log

    made = plot_training_curves(out, read_train_log(Path(run) / "train_log.csv"))
    target = out / f"training_curves_{Path(run).name}.png"
    made.replace(target)
    return target


def make_figures(out: str | Path, scenario: str = "complex", case: int = 3, attention_step: int = 20,
                 runs: list[str] | None = None) -> list[Path]:
    from .render import frames_from_policy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # each policy's episode once: Fig. 6 is a step of the SG-DQN episode of Fig. 5
    episodes = {name: frames_from_policy(name, scenario, "test", case) for name in fig5_policies(scenario)}
    paths = [fig5_trajectories(episodes, scenario, case, out),
             fig6_attention(episodes["sg_dqn"], scenario, case, attention_step, out)]
    paths += [training_curves(Path(r), out) for r in runs or []]
    return paths


def trajectory_figure(episodes, path: str | Path, max_panels: int = 6, every: int = 8) -> Path:
    """Save one panel per episode (the first ``max_panels``): robot and human paths, with the agents
    drawn as discs every ``every`` steps (darker = later), the goal as a red star.

    :param episodes: episodes with trajectories (``robot_xy``, ``humans``, ...: the bag reader's
        :class:`~sg_dqn_nav.ros.bags.BagEpisode`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    episodes = [e for e in episodes if len(e.robot_xy)][:max_panels]
    if not episodes:
        raise ValueError("no episode with odometry to plot")
    cols = min(3, len(episodes))
    rows = math.ceil(len(episodes) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax, ep in zip(axes.flat, episodes):
        robot = ep.robot_xy
        humans = np.stack(ep.humans) if ep.humans else np.zeros((0, 0, 5))
        radius = 0.3
        for t in range(0, len(robot), every):
            shade = 0.25 + 0.75 * t / max(1, len(robot) - 1)
            ax.add_patch(Circle(robot[t], radius, fill=False, color="goldenrod", alpha=shade, lw=1))
            if t < len(humans):
                for i, h in enumerate(humans[t]):
                    ax.add_patch(Circle(h[:2], h[4], fill=False, color=cmap(i % 10), alpha=shade, lw=0.8))
        for i in range(humans.shape[1] if humans.ndim == 3 else 0):
            ax.plot(humans[:, i, 0], humans[:, i, 1], color=cmap(i % 10), lw=0.8, alpha=0.7)
        ax.plot(robot[:, 0], robot[:, 1], color="goldenrod", lw=2.2, label="robot")
        ax.plot(*robot[0], "o", color="goldenrod")
        if ep.goal is not None:
            ax.plot(*ep.goal, "*", color="red", ms=14, label="goal")
        meta = ep.metadata
        outcome = ep.report.outcome if ep.report else meta.get("outcome", "?")
        end = f" at {ep.report.time:.2f} s" if ep.report else ""
        ax.set_title(f"case {meta.get('case_id', '?')}: {outcome}{end}", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-6, 6)
        ax.set_ylim(-6, 6)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(episodes):]:
        ax.axis("off")
    policy = episodes[0].metadata.get("policy", "?")
    scenario = episodes[0].metadata.get("scenario", "?")
    fig.suptitle(f"{policy} on {scenario} (from bags)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
