"""The crowd simulator: a holonomic robot among ORCA humans (CrowdNav / SG-DQN equivalent).

:class:`BatchCrowdSim` steps many episodes at once (numpy over the batch, one RVO2 simulator per
episode); :class:`CrowdSim` is the single-episode facade over a batch of one, so the two agree step
for step by construction and the tests check it across mixed batches.

Units: metres, seconds, m/s, world frame. Observations are world-frame:
robot (9,) = [px, py, vx, vy, radius, gx, gy, v_pref, theta]; humans (N, 5) = [px, py, vx, vy, radius].
The goal-aligned robot-centric transform is :func:`crowd_sim_node.frames.to_goal_frame`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

import numpy as np

from .config import SimConfig
from .kinematics import unicycle_step
from .orca import CentralizedOrca
from .reward import compute_reward, compute_reward_one
from .scenarios import case_rng, crowd_rng, generate_crowd, sample_new_goal

ROBOT_DIM = 9
HUMAN_DIM = 5


class Outcome(IntEnum):
    """How a step ended; shared by the simulator, the harness, the ROS nodes and the bags."""

    RUNNING = 0
    SUCCESS = 1
    COLLISION = 2
    TIMEOUT = 3


_RUNNING, _SUCCESS, _COLLISION = int(Outcome.RUNNING), int(Outcome.SUCCESS), int(Outcome.COLLISION)


@dataclass
class Observation:
    """World-frame state. Batched: robot (B, 9), humans (B, N, 5); single: robot (9,), humans (N, 5)."""

    robot: np.ndarray
    humans: np.ndarray


@dataclass
class StepInfo:
    """Per-step facts (arrays of shape (B,) in the batched form, scalars in the single form)."""

    outcome: np.ndarray
    """:class:`Outcome` codes."""
    min_separation: np.ndarray
    """Closest approach to any human over the step minus both radii, m."""
    discomfort: np.ndarray
    """A non-terminal step with ``min_separation`` below the discomfort distance."""
    time: np.ndarray
    """Simulated time after the step, s."""
    regoaled: np.ndarray
    """(B, N) bool (single: (N,)): humans that received a new goal at the end of the step."""


class BatchCrowdSim:
    """B independent episodes stepped together.

    Each episode has its own RVO2 simulator and its own random generator (seeded from its phase and
    case id), so an episode's trajectory never depends on which batch it shares.
    """

    def __init__(self, cfg: SimConfig, batch_size: int, human_num: int | None = None) -> None:
        """:param human_num: humans per episode; default ``cfg.human_num`` (what ``reset`` needs).
        Episodes started from a given crowd (:meth:`reset_episode_to`) may use another count."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        n = cfg.human_num if human_num is None else int(human_num)
        if n < 0:
            raise ValueError(f"human_num must be >= 0, got {human_num}")
        self.cfg = cfg
        self.batch_size = B = batch_size
        self.human_num = n
        self.robot_pos = np.zeros((B, 2))
        self.robot_vel = np.zeros((B, 2))
        self.robot_theta = np.full(B, cfg.robot_theta)
        """(B,) heading, rad: constant for a holonomic robot, turned by the steps of a unicycle one."""
        self.robot_goal = np.zeros((B, 2))
        self.human_pos = np.zeros((B, n, 2))
        self.human_vel = np.zeros((B, n, 2))
        self.human_goal = np.zeros((B, n, 2))
        self.human_radius = np.full((B, n), cfg.human_radius)
        self.reach_count = np.zeros((B, n), dtype=np.int64)
        """Steps each human ended within its radius of its goal (see ``SimConfig.regoal_count``)."""
        self.steps = np.zeros(B, dtype=np.int64)
        self.done = np.ones(B, dtype=bool)
        self.phase: list[str | None] = [None] * B
        """The case's phase; None for an episode started from a given crowd."""
        self.case_id = np.full(B, -1, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * B
        self._orca = [CentralizedOrca(cfg.orca, cfg.time_step) for _ in range(B)]
        self._priority_low_first = [(name, int(Outcome[name.upper()])) for name in reversed(cfg.terminal_priority)]
        self.turning_points: list[list[list[np.ndarray]]] = [[[] for _ in range(n)] for _ in range(B)]
        # Humans whose goal was replaced since their last step: a second replacement before they move
        # (an automatic re-goal, then a replayed goal) is the same turn.
        self._turned = np.zeros((B, n), dtype=bool)

    # ------------------------------------------------------------------ reset
    def _start(self, index: int, rng: np.random.Generator, phase: str | None, case_id: int,
               position: np.ndarray, goal: np.ndarray, radius: np.ndarray,
               robot_start: Sequence[float], robot_goal: Sequence[float]) -> None:
        self._rngs[index] = rng
        self.phase[index] = phase
        self.case_id[index] = case_id
        self.robot_pos[index] = robot_start
        self.robot_vel[index] = 0.0
        self.robot_theta[index] = self.cfg.robot_theta
        self.robot_goal[index] = robot_goal
        self.human_pos[index] = position
        self.human_vel[index] = 0.0
        self.human_goal[index] = goal
        self.human_radius[index] = radius
        self.reach_count[index] = 0
        self._turned[index] = False
        self.steps[index] = 0
        self.done[index] = False
        self.turning_points[index] = [[p.copy()] for p in position]

    def reset_episode(self, index: int, phase: str, case_id: int) -> None:
        """Start episode ``index`` of the batch on case (phase, case_id)."""
        cfg = self.cfg
        if self.human_num != cfg.human_num:
            raise ValueError(f"this batch holds {self.human_num} humans per episode; the {cfg.scenario} "
                             f"cases have {cfg.human_num}")
        rng = case_rng(phase, case_id, cfg.case_seeds)
        crowd = generate_crowd(rng, cfg)
        self._start(index, rng, phase, case_id, crowd.position, crowd.goal, crowd.radius,
                    cfg.robot_start, cfg.robot_goal)

    def reset(self, phase: str, case_ids: Sequence[int]) -> Observation:
        """Start every episode of the batch; ``case_ids`` has one id per episode."""
        if len(case_ids) != self.batch_size:
            raise ValueError(f"need {self.batch_size} case ids, got {len(case_ids)}")
        for i, case in enumerate(case_ids):
            self.reset_episode(i, phase, int(case))
        return self.observe()

    def reset_episode_to(self, index: int, humans: np.ndarray, seed: int = 0,
                         robot_start: Sequence[float] | None = None,
                         robot_goal: Sequence[float] | None = None) -> None:
        """Start episode ``index`` from a given crowd instead of a case.

        :param humans: (N, 4) ``[px, py, gx, gy]`` of every human, m, world frame; N = ``human_num``.
            Velocities start at zero, radii are ``cfg.human_radius``.
        :param seed: seeds the generator of the humans' later new goals (non-stop humans).
        :param robot_start: (2,) m; default the scenario's start. :param robot_goal: (2,) m; default
            the scenario's goal.
        """
        humans = _checked_array(humans, (self.human_num, 4), "humans", "[px, py, gx, gy] per human, m")
        start = _checked_array(self.cfg.robot_start if robot_start is None else robot_start, (2,),
                               "robot_start", "(x, y) in m")
        goal = _checked_array(self.cfg.robot_goal if robot_goal is None else robot_goal, (2,),
                              "robot_goal", "(x, y) in m")
        self._start(index, crowd_rng(seed), None, -1, humans[:, 0:2].copy(), humans[:, 2:4].copy(),
                    np.full(self.human_num, self.cfg.human_radius), start, goal)

    def reset_to(self, humans: np.ndarray, seeds: Sequence[int] | None = None) -> Observation:
        """Start every episode from a given crowd: ``humans`` (B, N, 4) ``[px, py, gx, gy]``, m;
        ``seeds`` one per episode for the later new goals (default 0, 1, ..)."""
        humans = np.asarray(humans, dtype=np.float64)
        if humans.ndim != 3 or humans.shape[0] != self.batch_size:
            raise ValueError(f"humans must have shape ({self.batch_size}, {self.human_num}, 4), got {humans.shape}")
        seeds = range(self.batch_size) if seeds is None else seeds
        if len(seeds) != self.batch_size:
            raise ValueError(f"need {self.batch_size} seeds, got {len(seeds)}")
        for b, seed in enumerate(seeds):
            self.reset_episode_to(b, humans[b], int(seed))
        return self.observe()

    def set_human_goals(self, index: int, goals: np.ndarray) -> np.ndarray:
        """Give the humans of episode ``index`` these goals for the coming steps (replay, scripted crowds).

        A goal that differs from the human's current one is a new goal, exactly like an automatic
        re-goal: its at-goal count restarts and, with ``regoal_resets_velocity``, its velocity is zeroed
        before the next ORCA step.

        :param goals: (N, 2) m, world frame. :return: (N,) bool, the humans whose goal changed.
        """
        goals = _checked_array(goals, (self.human_num, 2), "goals", "(gx, gy) per human, m")
        changed = (goals != self.human_goal[index]).any(-1)
        for i in np.flatnonzero(changed):
            self._new_goal(index, int(i), goals[i])
        return changed

    def _new_goal(self, b: int, i: int, goal: np.ndarray) -> None:
        self.human_goal[b, i] = goal
        self.reach_count[b, i] = 0
        if self.cfg.regoal_resets_velocity:
            self.human_vel[b, i] = 0.0
        if not self._turned[b, i]:
            self.turning_points[b][i].append(self.human_pos[b, i].copy())
            self._turned[b, i] = True

    # ------------------------------------------------------------ observation
    def observe(self) -> Observation:
        """World-frame observation of every episode: robot (B, 9), humans (B, N, 5)."""
        cfg, B = self.cfg, self.batch_size
        robot = np.empty((B, ROBOT_DIM))
        robot[:, 0:2] = self.robot_pos
        robot[:, 2:4] = self.robot_vel
        robot[:, 4] = cfg.robot_radius
        robot[:, 5:7] = self.robot_goal
        robot[:, 7] = cfg.robot_v_pref
        robot[:, 8] = self.robot_theta
        humans = np.concatenate([self.human_pos, self.human_vel, self.human_radius[..., None]], axis=-1)
        return Observation(robot, humans)

    @property
    def time(self) -> np.ndarray:
        """Simulated time of every episode, s."""
        return self.steps * self.cfg.time_step

    # ------------------------------------------------------------------- step
    def step(self, actions: np.ndarray, active: np.ndarray | None = None
             ) -> tuple[Observation, np.ndarray, np.ndarray, StepInfo]:
        """Advance the active, unfinished episodes by one time step.

        :param actions: (B, 2) robot velocities in the world frame, m/s; speeds above v_pref are
            scaled down to v_pref; a unicycle robot follows them as ``crowd_sim_node.kinematics`` says.
        :param active: optional (B,) bool; episodes that are inactive or already done are left as they are.
        :return: (observation, reward (B,), done (B,), info). Inactive episodes get reward 0 and
            outcome RUNNING.
        """
        cfg = self.cfg
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.batch_size, 2):
            raise ValueError(f"actions must have shape ({self.batch_size}, 2) (vx, vy in m/s), got {actions.shape}")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or inf; send a finite velocity (m/s)")
        live = ~self.done if active is None else (np.asarray(active, bool) & ~self.done)
        speed = np.sqrt((actions * actions).sum(-1, keepdims=True))
        actions = np.where(speed > cfg.robot_v_pref, actions * cfg.robot_v_pref / np.maximum(speed, 1e-12), actions)
        actions = np.where(live[:, None], actions, 0.0)
        theta = self.robot_theta
        if cfg.robot_kinematics == "unicycle":
            actions, turned = unicycle_step(actions, theta, cfg.rotation_constraint)
            theta = np.where(live, turned, theta)

        new_vel = self.human_vel.copy()
        for b in np.flatnonzero(live):
            new_vel[b] = self._orca[b].step(self.human_pos[b], self.human_vel[b], self.human_goal[b],
                                            self.human_radius[b])
        dt = cfg.time_step
        robot_next = self.robot_pos + actions * dt
        human_next = self.human_pos + new_vel * dt
        r = compute_reward(self.robot_pos, robot_next, self.robot_goal, cfg.robot_radius,
                           self.human_pos, human_next, self.human_radius, cfg.reward)

        steps = self.steps + live
        events = {
            "timeout": steps >= cfg.max_steps,
            "collision": r.collision,
            "success": r.reached_goal,
        }
        outcome = np.full(self.batch_size, _RUNNING, dtype=np.int64)
        for name, code in self._priority_low_first:  # the highest priority is written last
            outcome = np.where(events[name], code, outcome)
        outcome = np.where(live, outcome, _RUNNING)
        rw = cfg.reward
        terminal = np.where(outcome == _SUCCESS, rw.success_reward,
                            np.where(outcome == _COLLISION, rw.collision_penalty, 0.0))
        reward = np.where(live, r.shaping + terminal, 0.0)
        done_now = live & (outcome != _RUNNING)
        discomfort = live & (outcome == _RUNNING) & (r.min_separation < rw.discomfort_dist)

        self.robot_theta = theta
        if live.all():  # the usual case (always, for one episode): nothing to keep from before
            self.robot_pos, self.robot_vel, self.human_pos, self.human_vel = robot_next, actions, human_next, new_vel
        else:
            live2 = live[:, None]
            self.robot_pos = np.where(live2, robot_next, self.robot_pos)
            self.robot_vel = np.where(live2, actions, self.robot_vel)
            self.human_pos = np.where(live2[..., None], human_next, self.human_pos)
            self.human_vel = np.where(live2[..., None], new_vel, self.human_vel)
        self.steps = steps
        self.done = self.done | done_now
        self._turned &= ~live[:, None]
        regoaled = self._regoal(live) if cfg.regoal else np.zeros_like(self._turned)
        info = StepInfo(outcome=outcome, min_separation=np.where(live, r.min_separation, np.inf),
                        discomfort=discomfort, time=self.time, regoaled=regoaled)
        return self.observe(), reward, done_now, info

    def _regoal(self, live: np.ndarray) -> np.ndarray:
        """Non-stop humans: a new goal after ``regoal_steps`` steps at the goal (reference: checked
        after the step, on the new positions, humans in index order). Returns (B, N) bool: who got one."""
        cfg = self.cfg
        dist = np.sqrt(((self.human_pos - self.human_goal) ** 2).sum(-1))
        counted = next_reach_count(self.reach_count, dist < self.human_radius, cfg.regoal_count)
        self.reach_count = np.where(live[:, None], counted, self.reach_count)
        regoaled = live[:, None] & (self.reach_count >= cfg.regoal_steps)
        for b, i in zip(*np.nonzero(regoaled)):
            self._draw_new_goal(int(b), int(i))
        return regoaled

    def _draw_new_goal(self, b: int, i: int) -> None:
        """A re-goal for human ``i`` of episode ``b``. Goals are drawn one human at a time (in index order),
        each rejected against the goals as they stand then."""
        cfg = self.cfg
        goals = [self.robot_goal[b]] + list(self.human_goal[b])
        radii = [cfg.robot_radius] + list(self.human_radius[b])
        self._new_goal(b, i, sample_new_goal(self._rngs[b], cfg, goals, radii))


def next_reach_count(reach_count: np.ndarray, at_goal: np.ndarray, rule: str) -> np.ndarray:
    """Each human's step count toward a new goal after a step that leaves them ``at_goal`` (bool, same shape):
    ``since_regoal`` counts every step at the goal since the last new goal (the reference's), else only the
    consecutive ones (an excursion resets the count)."""
    if rule == "since_regoal":
        return reach_count + at_goal
    return np.where(at_goal, reach_count + 1, 0)


def _checked_array(value, shape: tuple[int, ...], name: str, layout: str) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` with finite entries, or a ValueError that says why."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numbers, {layout}: {exc}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} ({layout}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf ({layout})")
    return arr


@dataclass
class StepResult:
    observation: Observation
    reward: float
    done: bool
    outcome: Outcome
    min_separation: float
    discomfort: bool
    time: float
    regoaled: np.ndarray
    """(N,) bool: humans that received a new goal at the end of the step."""


class CrowdSim:
    """Single-episode simulator: ``reset(phase, case_id)`` (or ``reset_to(humans)``) then
    ``step(velocity)`` until ``done``."""

    def __init__(self, cfg: SimConfig | None = None) -> None:
        self.cfg = cfg or SimConfig()
        self._batch = BatchCrowdSim(self.cfg, 1)
        self._max_steps = self.cfg.max_steps  # SimConfig is frozen: computed once, not per step

    def _batch_of(self, human_num: int) -> BatchCrowdSim:
        if self._batch.human_num != human_num:
            self._batch = BatchCrowdSim(self.cfg, 1, human_num)
        return self._batch

    def reset(self, phase: str, case_id: int) -> Observation:
        """Start the case; returns the world-frame observation robot (9,), humans (N, 5)."""
        obs = self._batch_of(self.cfg.human_num).reset(phase, [case_id])
        return Observation(obs.robot[0], obs.humans[0])

    def reset_to(self, humans: np.ndarray, seed: int = 0, robot_start: Sequence[float] | None = None,
                 robot_goal: Sequence[float] | None = None) -> Observation:
        """Start from a given crowd, like :meth:`reset` for a case.

        :param humans: (N, 4) ``[px, py, gx, gy]`` per human, m, world frame (any N >= 0); velocities
            start at zero. :param seed: seeds the humans' later new goals.
        :param robot_start: (2,) m, default the scenario's start. :param robot_goal: (2,) m, default its goal.
        :return: the observation robot (9,), humans (N, 5).
        """
        try:
            n = len(humans)
        except TypeError:
            raise ValueError(f"humans must be an (N, 4) array of [px, py, gx, gy], "
                             f"got {type(humans).__name__}") from None
        batch = self._batch_of(n)
        batch.reset_episode_to(0, humans, seed, robot_start, robot_goal)
        return self.observe()

    def set_human_goals(self, goals: np.ndarray) -> np.ndarray:
        """Give the humans these goals (N, 2), m, from the next step on; a changed goal is a new goal
        (count restarted, velocity zeroed as the reference does). Returns (N,) bool: who changed."""
        if self._batch.done[0]:
            raise RuntimeError("the episode is over (or was never started): call reset or reset_to first")
        return self._batch.set_human_goals(0, goals)

    def step(self, velocity: Sequence[float]) -> StepResult:
        """Move the robot with a world-frame velocity (vx, vy) in m/s for one time step.

        The same step as :meth:`BatchCrowdSim.step` for a batch of one, bit for bit (``test_env.py`` checks
        it on mixed batches), computed on Python floats: with a handful of humans numpy's per-call
        overhead would be most of the step. Same state, same RVO2 simulator, same reward operations.
        """
        b = self._batch
        if b.done[0]:
            raise RuntimeError("the episode is over (or was never started): call reset(phase, case_id)")
        try:
            vx, vy = velocity
            vx, vy = float(vx), float(vy)
        except (TypeError, ValueError):
            raise ValueError(f"velocity must be (vx, vy) in m/s, got {velocity!r}") from None
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise ValueError("actions contain NaN or inf; send a finite velocity (m/s)")
        cfg = self.cfg
        speed = math.sqrt(vx * vx + vy * vy)
        if speed > cfg.robot_v_pref:  # scaled to v_pref, as the batch does
            vx, vy = vx * cfg.robot_v_pref / max(speed, 1e-12), vy * cfg.robot_v_pref / max(speed, 1e-12)
        theta = float(b.robot_theta[0])
        if cfg.robot_kinematics == "unicycle":  # the batch's own numpy operations: the same numbers
            driven, turned = unicycle_step(np.array([[vx, vy]]), np.array([theta]), cfg.rotation_constraint)
            (vx, vy), theta = driven[0].tolist(), float(turned[0])

        human_pos, human_goal = b.human_pos[0].tolist(), b.human_goal[0].tolist()
        radii = b.human_radius[0].tolist()
        new_vel = b._orca[0].step_lists(human_pos, b.human_vel[0].tolist(), human_goal, radii)
        dt = cfg.time_step
        (rx, ry), goal = b.robot_pos[0].tolist(), b.robot_goal[0].tolist()
        robot_next = (rx + vx * dt, ry + vy * dt)
        human_next = [(px + ux * dt, py + uy * dt) for (px, py), (ux, uy) in zip(human_pos, new_vel)]
        r = compute_reward_one((rx, ry), robot_next, goal, cfg.robot_radius, human_pos, human_next, radii, cfg.reward)

        steps = int(b.steps[0]) + 1
        events = {"timeout": steps >= self._max_steps, "collision": r.collision, "success": r.reached_goal}
        outcome = _RUNNING
        for name, code in b._priority_low_first:  # the highest priority is written last
            if events[name]:
                outcome = code
        rw = cfg.reward
        terminal = rw.success_reward if outcome == _SUCCESS else (rw.collision_penalty if outcome == _COLLISION
                                                                   else 0.0)
        reward = r.shaping + terminal
        done = outcome != _RUNNING
        discomfort = not done and r.min_separation < rw.discomfort_dist

        b.robot_pos = np.array([robot_next])
        b.robot_vel = np.array([[vx, vy]])
        b.robot_theta = np.array([theta])
        n = len(human_pos)
        b.human_pos = np.array([human_next]).reshape(1, n, 2)
        b.human_vel = np.array([new_vel], dtype=np.float64).reshape(1, n, 2)
        b.steps[0] = steps
        b.done[0] = done
        b._turned[0] = False
        regoaled = self._regoal(human_next, human_goal, radii) if cfg.regoal else np.zeros(n, dtype=bool)
        robot = np.array([robot_next[0], robot_next[1], vx, vy, cfg.robot_radius, goal[0], goal[1],
                          cfg.robot_v_pref, theta])
        humans = np.concatenate([b.human_pos[0], b.human_vel[0], b.human_radius[0][:, None]], axis=-1)
        return StepResult(Observation(robot, humans), reward, done, Outcome(outcome), r.min_separation,
                          discomfort, steps * dt, regoaled)

    def _regoal(self, human_pos: list, human_goal: list, radii: list) -> np.ndarray:
        """:meth:`BatchCrowdSim._regoal` for the one episode, on the step's new positions (lists)."""
        cfg, b = self.cfg, self._batch
        counts = b.reach_count[0].tolist()
        since_regoal = cfg.regoal_count == "since_regoal"
        for i, ((px, py), (gx, gy), r_h) in enumerate(zip(human_pos, human_goal, radii)):
            dx, dy = px - gx, py - gy
            at_goal = math.sqrt(dx * dx + dy * dy) < r_h
            counts[i] = counts[i] + at_goal if since_regoal else (counts[i] + 1 if at_goal else 0)
        b.reach_count[0] = counts
        regoaled = np.zeros(len(counts), dtype=bool)
        for i in [i for i, count in enumerate(counts) if count >= cfg.regoal_steps]:
            regoaled[i] = True
            b._draw_new_goal(0, i)
        return regoaled

    def observe(self) -> Observation:
        obs = self._batch.observe()
        return Observation(obs.robot[0], obs.humans[0])

    @property
    def human_goals(self) -> np.ndarray:
        """(N, 2) current goals of the humans (hidden state; for plots and RViz), m."""
        return self._batch.human_goal[0].copy()

    @property
    def turning_points(self) -> list[list[np.ndarray]]:
        """Per human: the start and every position where it received a new goal (m)."""
        return self._batch.turning_points[0]

    @property
    def time(self) -> float:
        return float(self._batch.time[0])

    @property
    def done(self) -> bool:
        return bool(self._batch.done[0])
