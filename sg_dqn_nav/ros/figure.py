"""A recorded bag as the frames ``sg_dqn_nav.tools.render`` draws (``render --bag``); the drawing itself is in
``sg_dqn_nav.tools``."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from crowd_sim_node.config import SCENARIOS, TIME_STEP
from crowd_sim_node.env import Observation

from ..tools.render import EpisodeFrames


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
