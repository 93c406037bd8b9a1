"""Drawing recorded episodes: the trajectory figure (matplotlib, Agg backend: no display needed) and a bag's
frames for ``sg_dqn_nav.tools.render`` (``render --bag``)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SCENARIOS, TIME_STEP
from crowd_sim_node.env import Observation

from ..tools.render import EpisodeFrames


def trajectory_figure(episodes, path: str | Path, max_panels: int = 6, every: int = 8) -> Path:
    """Save one panel per episode (the first ``max_panels``): robot and human paths, with the agents
    drawn as discs every ``every`` steps (darker = later), the goal as a red star.

    :param episodes: :class:`~sg_dqn_nav.ros.bags.BagEpisode` objects read with trajectories.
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


def frames_from_bag(folder: str | Path) -> EpisodeFrames:
    """The recorded robot positions and crowds of one episode bag (one frame per /humans message)."""
    from .bags import read_bag

    ep = read_bag(folder, trajectory=True)
    if not ep.humans or len(ep.robot_xy) == 0:
        raise ValueError(f"{folder}: no /odom and /humans messages to draw")
    goal = ep.goal if ep.goal is not None else np.array([np.nan, np.nan])
    T = min(len(ep.humans), len(ep.robot_xy))
    states = []
    for t in range(T):
        robot = np.array([*ep.robot_xy[t], 0.0, 0.0, 0.3, *goal, 1.0, np.pi / 2])
        states.append(Observation(robot, ep.humans[t]))
    meta = ep.metadata
    outcome = meta.get("outcome", "unknown")
    title = (f"{meta.get('policy', '?')} on {meta.get('scenario', '?')}, {meta.get('phase', '?')} "
             f"case {meta.get('case_id', '?')}")
    scenario = meta.get("scenario") if meta.get("scenario") in SCENARIOS else "simple"
    return EpisodeFrames(states, [None] * T, [None] * T, outcome, title, TIME_STEP, scenario)
