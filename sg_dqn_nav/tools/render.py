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
    from ..methods import make_policy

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


def render_scene(world: Observation, human_goals: np.ndarray | None, trail: np.ndarray, cfg: SimConfig,
                 title: str, size_px: int = 480, attention: np.ndarray | None = None) -> np.ndarray:
    """The scene as an (H, W, 3) uint8 image: robot (yellow) and humans with their radii, the robot's goal,
    everyone's trail so far. ``trail``: (T, 2 + 2N) robot and human positions per step, m. ``attention``:
    (N,) weights of the robot's attention on each human (SG-DQN), drawn as the humans' fill colour with a
    colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(size_px / 80, size_px / 80), dpi=80)
    with_bar = attention is not None and len(attention) > 0
    ax = fig.add_axes([0.1, 0.08, 0.7, 0.8] if with_bar else [0.1, 0.08, 0.86, 0.84])
    lim = max(cfg.circle_radius + 1.5, cfg.square_width / 2 + 1.0)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    n = world.humans.shape[0]
    colors = plt.cm.tab10(np.arange(max(n, 1)) % 10)
    if len(trail) > 1:
        ax.plot(trail[:, 0], trail[:, 1], color="goldenrod", lw=1)
        for i in range(n):
            ax.plot(trail[:, 2 + 2 * i], trail[:, 3 + 2 * i], color=colors[i], lw=0.8, alpha=0.6)
    cmap = plt.cm.Reds
    for i, (x, y, _, _, r) in enumerate(world.humans):
        if attention is not None:
            ax.add_patch(plt.Circle((x, y), r, color=cmap(float(attention[i]) / max(float(attention.max()), 1e-9)),
                                    ec=colors[i], lw=1.5))
        else:
            ax.add_patch(plt.Circle((x, y), r, fill=False, color=colors[i], lw=1.5))
        if human_goals is not None:
            ax.plot(*human_goals[i], marker="x", color=colors[i], ms=4, alpha=0.5)
    if with_bar:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0.0, max(float(attention.max()), 1e-9)))
        fig.colorbar(sm, cax=fig.add_axes([0.83, 0.08, 0.03, 0.8]), label="attention weight")
    rx, ry, _, _, rr, gx, gy = world.robot[:7]
    ax.add_patch(plt.Circle((rx, ry), rr, color="gold", zorder=3))
    ax.plot(gx, gy, marker="*", color="red", ms=14, zorder=3)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image
