"""The evaluation harness: run held-out cases with a policy and compute the paper's row."""
from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.crowd_file import CrowdSpec
from crowd_sim_node.detections import DetectorConfig, detect
from crowd_sim_node.env import BatchCrowdSim, CrowdSim, Outcome
from crowd_sim_node.metrics import EpisodeRecord, compute_metrics
from crowd_sim_node.social import episode_social_metrics

from .common.policy import Policy
from .tracking import PeopleTracker, TrackerConfig, TrackingStats


def run_episode(sim: CrowdSim, policy: Policy, phase: str, case_id: int,
                trajectory: list | None = None) -> EpisodeRecord:
    """One episode of case (phase, case_id); the run time is measured around ``policy.predict`` only.

    :param trajectory: if given, receives one (robot (9,), humans (N, 5)) per step, start included.
    """
    return _run_from(sim, policy, sim.reset(phase, case_id), case_id, trajectory)


def run_crowd_episode(sim: CrowdSim, policy: Policy, crowd: CrowdSpec, index: int,
                      trajectory: list | None = None) -> EpisodeRecord:
    """One episode from a given starting crowd (a crowd file's entry ``index``, its record's case id)."""
    obs = sim.reset_to(crowd.humans, crowd.seed, crowd.robot_start, crowd.robot_goal)
    return _run_from(sim, policy, obs, index, trajectory)


def _run_from(sim: CrowdSim, policy: Policy, obs, case_id: int, trajectory: list | None) -> EpisodeRecord:
    policy.reset()
    rewards, min_seps, decision_ms = [], [], []
    discomfort_steps = 0
    states = trajectory if trajectory is not None else []  # every state, for the social metrics
    states.append((obs.robot.copy(), obs.humans.copy()))
    while True:
        t0 = time.perf_counter()
        action = policy.predict(obs.robot, obs.humans)
        decision_ms.append((time.perf_counter() - t0) * 1e3)
        res = sim.step(action)
        rewards.append(res.reward)
        min_seps.append(res.min_separation)
        discomfort_steps += int(res.discomfort)
        obs = res.observation
        states.append((obs.robot.copy(), obs.humans.copy()))
        if res.done:
            social = episode_social_metrics(np.stack([r for r, _ in states]), np.stack([h for _, h in states]),
                                            sim.cfg.time_step)
            return EpisodeRecord(case_id=int(case_id), outcome=res.outcome.name.lower(), time=res.time,
                                 rewards=rewards, discomfort_steps=discomfort_steps,
                                 min_separations=min_seps, decision_ms=decision_ms, social=social)


class MovedScenes:
    """``policy`` shown every episode turned about the origin by a random angle and shifted (a robot whose world is
    not the simulator's: a ROS goal in any direction and place), its commands turned back. A new rigid motion per
    episode (each :meth:`reset`), drawn from ``seed``: angle uniform in [-pi, pi), shift uniform in +-``reach`` m."""

    def __init__(self, policy: Policy, seed: int, reach: float = 50.0) -> None:
        self.policy, self.name = policy, policy.name
        self._rng, self.reach = np.random.default_rng(seed), reach
        self.reset()

    def reset(self) -> None:
        self.policy.reset()
        angle = self._rng.uniform(-np.pi, np.pi)
        self.angle, self.shift = angle, self._rng.uniform(-self.reach, self.reach, 2)
        self._rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])

    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        rot, shift = self._rot, self.shift
        r, h = np.array(robot, dtype=np.float64), np.array(humans, dtype=np.float64).reshape(-1, 5)
        r[0:2], r[2:4], r[5:7] = rot @ r[0:2] + shift, rot @ r[2:4], rot @ r[5:7] + shift
        r[8] = r[8] + self.angle
        h[:, 0:2], h[:, 2:4] = h[:, 0:2] @ rot.T + shift, h[:, 2:4] @ rot.T
        return rot.T @ np.asarray(self.policy.predict(r, h), dtype=np.float64)


class TrackedCrowd:
    """``policy`` deciding on the crowd a :class:`sg_dqn_nav.tracking.PeopleTracker` builds from simulated detections
    (``crowd_sim_node.detections``: noisy positions, misses, false positives) instead of the true crowd: what it does
    behind a people detector. A new detection stream per episode (each :meth:`reset`), drawn from ``seed``;
    :attr:`stats` compares the tracked crowd with the true one."""

    def __init__(self, policy: Policy, detector: DetectorConfig, time_step: float, seed: int = 0,
                 tracker: TrackerConfig | None = None) -> None:
        self.policy, self.name = policy, policy.name
        self.detector, self.time_step = detector, time_step
        self.tracker, self.stats = PeopleTracker(tracker), TrackingStats()
        self._seeds = np.random.SeedSequence(seed)
        self.reset()

    def reset(self) -> None:
        self.policy.reset()
        self.tracker.reset()
        self.stats.new_episode()
        self._rng = np.random.default_rng(self._seeds.spawn(1)[0])
        self._first = True

    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        detections = detect(humans, np.asarray(robot)[0:2], self.detector, self._rng)
        tracked, ids = self.tracker.update(detections, 0.0 if self._first else self.time_step)
        self._first = False
        self.stats.add(humans, tracked, ids)
        return self.policy.predict(robot, tracked)


def evaluate(policy: Policy, cfg: SimConfig, first_case: int = 0, cases: int = 1000, phase: str = "test",
             progress: bool = True, on_episode: Callable[[EpisodeRecord], None] | None = None,
             crowds: Sequence[CrowdSpec] | None = None, moved_scenes: int | None = None,
             detections: DetectorConfig | None = None, detection_seed: int = 0
             ) -> tuple[dict, list[EpisodeRecord]]:
    """Run cases ``first_case .. first_case + cases - 1`` of ``phase``, or, when ``crowds`` is given,
    one episode from each of those starting crowds (record ``case_id`` = index in ``crowds``);
    returns (metrics, records). ``moved_scenes``: the policy sees each episode turned and shifted
    (:class:`MovedScenes` with this seed). ``detections``: the policy sees the crowd through a detector with this
    error model and the people tracker (:class:`TrackedCrowd`); ``metrics['tracking']`` says how well it followed."""
    if moved_scenes is not None:
        policy = MovedScenes(policy, moved_scenes)
    if detections is not None:
        policy = TrackedCrowd(policy, detections, cfg.time_step, detection_seed)
    if crowds is not None:
        if not crowds:
            raise ValueError("no crowds to run")
        episodes = [(i, lambda sim, i=i: run_crowd_episode(sim, policy, crowds[i], i)) for i in range(len(crowds))]
    else:
        if cases < 1 or first_case < 0:
            raise ValueError("need cases >= 1 and first_case >= 0")
        episodes = [(c, lambda sim, c=c: run_episode(sim, policy, phase, c))
                    for c in range(first_case, first_case + cases)]
    sim = CrowdSim(cfg)
    records: list[EpisodeRecord] = []
    # One untimed warm-up decision: a policy's first call may build caches (SG-DQN traces its networks).
    if crowds is not None:
        c0 = crowds[0]
        warm = sim.reset_to(c0.humans, c0.seed, c0.robot_start, c0.robot_goal)
    else:
        warm = sim.reset(phase, first_case)
    policy.predict(warm.robot, warm.humans)
    policy.reset()
    if isinstance(policy, TrackedCrowd):
        policy.stats = TrackingStats()  # not the warm-up's state
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(episodes), desc=f"{policy.name}/{cfg.scenario}", unit="ep", dynamic_ncols=True)
    for _, run in episodes:
        rec = run(sim)
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
        if bar is not None:
            n = len(records)
            bar.update(1)
            bar.set_postfix(success=f"{sum(r.outcome == 'success' for r in records) / n:.3f}",
                            collision=f"{sum(r.outcome == 'collision' for r in records) / n:.3f}")
    if bar is not None:
        bar.close()
    metrics = compute_metrics(records, cfg.time_limit, cfg.time_step, v_pref=cfg.robot_v_pref)
    if isinstance(policy, TrackedCrowd):
        metrics["tracking"] = policy.stats.summary()
    return metrics, records


def run_batched_episodes(batch_policy: Callable[[np.ndarray, np.ndarray], np.ndarray], cfg: SimConfig,
                         phase: str, case_ids: list[int]) -> list[EpisodeRecord]:
    """All ``case_ids`` at once with a batched policy (validation during training).

    :param batch_policy: (robot (B, 9), humans (B, N, 5)) world frame -> velocities (B, 2) world frame.
    :return: one record per case, in the order of ``case_ids``; no run time is recorded.
    """
    sim = BatchCrowdSim(cfg, len(case_ids))
    obs = sim.reset(phase, case_ids)
    rewards: list[list[float]] = [[] for _ in case_ids]
    min_seps: list[list[float]] = [[] for _ in case_ids]
    discomfort = np.zeros(len(case_ids), dtype=np.int64)
    outcome = np.zeros(len(case_ids), dtype=np.int64)
    end_time = np.zeros(len(case_ids))
    while not sim.done.all():
        live = ~sim.done
        velocities = np.zeros((len(case_ids), 2))
        velocities[live] = batch_policy(obs.robot[live], obs.humans[live])
        obs, reward, done, info = sim.step(velocities)
        for b in np.flatnonzero(live):
            rewards[b].append(float(reward[b]))
            min_seps[b].append(float(info.min_separation[b]))
        discomfort += info.discomfort
        outcome = np.where(done, info.outcome, outcome)
        end_time = np.where(done, info.time, end_time)
    return [EpisodeRecord(case_id=int(c), outcome=Outcome(int(outcome[b])).name.lower(), time=float(end_time[b]),
                          rewards=rewards[b], discomfort_steps=int(discomfort[b]), min_separations=min_seps[b])
            for b, c in enumerate(case_ids)]
