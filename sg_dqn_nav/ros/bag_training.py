"""Training data from recorded bags (``sg-dqn-nav train ... --from-bags DIR``); no ROS graph needed.

Each episode bag (one per episode, written by the ``recorder``) holds the robot odometry and the crowd
of every state k = 0..T, the goal, and the simulator's per-step reports (reward, outcome). From them we
rebuild world-frame transitions (s_k, a_k, r_k, s_{k+1}, done_k):

- robot state s_k = [p_k, v_k, radius, goal, v_pref, theta] with v_k = (p_k - p_{k-1}) / dt (v_0 = 0),
  exact for the holonomic robot;
- the executed velocity (p_{k+1} - p_k) / dt is snapped to the nearest of the 81 actions in the planning
  frame of the run's input frame (the goal frame of s_k, or the world for 'reference')
  (exact for SG-DQN's own bags; an approximation for a continuous policy such as ORCA,
  which is harmless for the environment model, whose targets do not depend on the action);
- radius and v_pref come from the scenario named in the bag's metadata.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import action_table, to_goal_frame


@dataclass
class Transitions:
    """World-frame transitions: robot (T, 9), humans (T, N, 5), action (T,), reward (T,), done (T,)."""

    robot: np.ndarray
    humans: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_robot: np.ndarray
    next_humans: np.ndarray
    done: np.ndarray
    terminal_step: np.ndarray
    """True for the last step of an episode that ended in success or collision."""

    def __len__(self) -> int:
        return int(self.action.shape[0])


def episode_transitions(path: str | Path, sim_cfg: SimConfig | None = None, input_frame: str = "goal") -> Transitions:
    """The transitions of one episode bag, actions indexed in the planning frame of ``input_frame``; ValueError when
    the bag is incomplete or inconsistent."""
    from .bags import read_bag

    ep = read_bag(path, trajectory=True)
    record = ep.record()  # raises if steps are missing or disagree with the episode report
    cfg = sim_cfg or SimConfig.for_scenario(ep.metadata.get("scenario", "simple"))
    if cfg.robot_kinematics != "holonomic":
        raise ValueError(f"bag transitions are read for a holonomic robot (a bag has no headings); this robot is "
                         f"{cfg.robot_kinematics}")
    T = len(record.rewards)
    pos, vel, crowds = ep.states(cfg.time_step)  # one state per stamp; v_k, k = 0..T
    if pos.shape[0] != T + 1 or len(crowds) != T + 1 or ep.goal is None:
        raise ValueError(f"{path}: expected {T + 1} odometry and crowd messages and a goal, found "
                         f"{pos.shape[0]} / {len(crowds)} / {'one' if ep.goal is not None else 'none'}")
    robot = np.empty((T + 1, 9))
    robot[:, 0:2], robot[:, 2:4] = pos, vel
    robot[:, 4], robot[:, 5:7] = cfg.robot_radius, np.asarray(ep.goal, float)[:2]
    robot[:, 7], robot[:, 8] = cfg.robot_v_pref, cfg.robot_theta
    humans = np.stack([np.asarray(h, dtype=np.float64) for h in crowds])
    # The executed velocity of step k in the goal frame of s_k: to_goal_frame rotates relative positions, so a
    # pseudo-human at p_k + v_{k+1} comes out at v_{k+1}; then snap it to the nearest action.
    if input_frame == "reference":  # actions fixed in the world (the episode frame of the benchmark)
        planned = vel[1:]
    else:
        executed = np.zeros((T, 1, 5))
        executed[:, 0, 0:2] = robot[:T, 0:2] + vel[1:]
        planned = to_goal_frame(robot[:T], executed)[1][:, 0, 0:2]
    table = action_table(cfg.robot_v_pref)
    action = np.argmin(((planned[:, None, :] - table[None]) ** 2).sum(-1), axis=1)
    done = np.zeros(T, dtype=bool)
    if record.outcome in ("success", "collision"):
        done[-1] = True
    return Transitions(robot[:T], humans[:T], action, np.asarray(record.rewards), robot[1:], humans[1:],
                       done.astype(np.float64), done.copy())


def transitions_from_bags(folder: str | Path, sim_cfg: SimConfig, input_frame: str = "goal") -> Transitions:
    """All episodes of a folder of bags, concatenated; refuses bags of another crowd size."""
    from .bags import find_bags

    parts = []
    for path in find_bags(folder):
        tr = episode_transitions(path, sim_cfg, input_frame)
        if tr.humans.shape[1] != sim_cfg.human_num:
            raise ValueError(f"{path} has {tr.humans.shape[1]} humans; the {sim_cfg.scenario} scenario has "
                             f"{sim_cfg.human_num}")
        parts.append(tr)
    return Transitions(*[np.concatenate([getattr(p, f) for p in parts]) for f in Transitions.__dataclass_fields__])


def prefill_from_bags(folder: str | Path, sim_cfg: SimConfig, terminal_transitions: bool):
    """A ``prefill(memory)`` callable for :func:`sg_dqn_nav.training.train.train_seeds`: every seed's replay memory
    receives the same recorded transitions."""
    def prefill(memory) -> None:
        tr = transitions_from_bags(folder, sim_cfg, memory.input_frame)
        keep = np.ones(len(tr), bool) if terminal_transitions else ~tr.terminal_step
        for s in range(memory.seeds):
            memory.add(tr.robot[keep], tr.humans[keep], tr.action[keep], tr.reward[keep], tr.next_robot[keep],
                       tr.next_humans[keep], tr.done[keep], seed=s)
        print(f"replay memory prefilled with {int(keep.sum())} transitions from {folder}"
              f"{f' (each of {memory.seeds} seeds)' if memory.seeds > 1 else ''}", flush=True)
    return prefill
