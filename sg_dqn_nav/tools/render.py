"""``sg-dqn-nav render``: one episode as an animated GIF (or one step as a PNG), from a fresh simulation or a bag.

A frame shows the robot and the humans with their radii, their trails, the robot's goal, the time and, at the
end, the outcome; for SG-DQN the robot's first-layer attention on each human colours it (a colour bar gives
the scale). Bags hold no attention, so a bag's frames show the crowd only; they are read in the ROS wing
(``sg_dqn_nav.ros.figure.frames_from_bag``), which the core does not import.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim, Observation


@dataclass
class EpisodeFrames:
    """What each frame shows: per step t = 0..T, the world-frame state and optional extras."""

    states: list[Observation]
    goals: list[np.ndarray | None]
    attention: list[np.ndarray | None]
    outcome: str
    title: str
    time_step: float
    scenario: str
    """'simple' or 'complex': sets the drawing's extent."""


def frames_from_policy(policy_name: str, scenario: str, phase: str, case: int,
                       model: str | None = None) -> EpisodeFrames:
    """Run case (phase, case) with the policy, recording every state (and SG-DQN's attention)."""
    from ..policies import make_policy

    cfg = SimConfig.for_scenario(scenario)
    policy = make_policy(policy_name, cfg, model)
    sim = CrowdSim(cfg)
    obs = sim.reset(phase, case)
    policy.reset()
    attend = getattr(policy, "attention", None)
    states, goals, attention = [obs], [sim.human_goals], []
    while True:
        attention.append(attend(obs.robot, obs.humans)[1:] if attend is not None else None)
        res = sim.step(policy.predict(obs.robot, obs.humans))
        obs = res.observation
        states.append(obs)
        goals.append(sim.human_goals)
        if res.done:
            break
    attention.append(attend(obs.robot, obs.humans)[1:] if attend is not None else None)
    return EpisodeFrames(states, goals, attention, res.outcome.name.lower(),
                         f"{policy_name} on {scenario}, {phase} case {case}", cfg.time_step, scenario)


def draw(frames: EpisodeFrames, t: int) -> np.ndarray:
    """Frame ``t`` as an (H, W, 3) uint8 image."""
    from ..gym import render_scene

    cfg = SimConfig.for_scenario(frames.scenario)
    if not 0 <= t < len(frames.states):
        raise ValueError(f"step {t} is outside the episode (0..{len(frames.states) - 1})")
    trail = np.array([np.concatenate([s.robot[0:2], s.humans[:, 0:2].ravel()]) for s in frames.states[: t + 1]])
    last = t == len(frames.states) - 1
    title = f"{frames.title}\nt = {t * frames.time_step:.2f} s" + (f", {frames.outcome}" if last else "")
    return render_scene(frames.states[t], frames.goals[t], trail, cfg, title, attention=frames.attention[t])


def write(frames: EpisodeFrames, out: str | Path, step: int | None = None, fps: float = 4.0) -> Path:
    """A GIF of the whole episode (``.gif``) or one step as a PNG (``.png``, step ``step``, default the last)."""
    from PIL import Image

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ValueError(f"--out must end in .gif (animation) or .png (one step), got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        Image.fromarray(draw(frames, len(frames.states) - 1 if step is None else step)).save(out)
        return out
    images = [Image.fromarray(draw(frames, t)) for t in range(len(frames.states))]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return out
