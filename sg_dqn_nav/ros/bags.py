"""Reading the recorder's bags without a ROS graph: episodes, trajectories and the paper's metrics.

Uses rosbags (``AnyReader``; the message definitions are taken from the bag) and the same
:mod:`msg_adapters` readers as the live nodes. :func:`bag_metrics` rebuilds each episode's
:class:`~crowd_sim_node.metrics.EpisodeRecord` from the ``/crowd_sim/step`` reports (exact float64
rewards) and the ``/crowd_sim/episode`` report, then calls the same
:func:`~crowd_sim_node.metrics.compute_metrics` as ``sg-dqn-nav evaluate``; the run time column is
N/A (a bag holds no decision timings).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.metrics import EpisodeRecord, compute_metrics, format_table
from crowd_sim_node.social import format_social, social_metrics
from msg_adapters import topics

# The topics a bag's episode is read from, as recorded in the root namespace (msg_adapters.topics holds the names).
STEP_TOPIC = "/" + topics.STEP
EPISODE_TOPIC = "/" + topics.EPISODE
ODOM_TOPIC = "/" + topics.ODOM
HUMANS_TOPIC = "/" + topics.HUMANS
GOAL_TOPIC = "/" + topics.GOAL


@lru_cache(maxsize=1)
def typestore():
    """The rosbags type store of ROS 2 Jazzy (every common_interfaces message)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def rosbags_qos(profile):
    """An rclpy QoSProfile -> the rosbags ``Qos`` stored as the bag's offered QoS."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    infinite = QosTime(sec=9223372036, nsec=854775807)  # what rosbag2 writes for "unset"
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)), deadline=infinite, lifespan=infinite,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=infinite,
               avoid_ros_namespace_conventions=False)


class BadBag(ValueError):
    """A bag that cannot be read (cut file, broken metadata.yaml, missing metadata): the message says why."""


def custom_metadata(path: str | Path) -> dict[str, str]:
    """The ``custom_data`` of a bag's metadata.yaml (what the recorder's ``set_custom_data`` wrote)."""
    import yaml

    meta = Path(path) / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        return dict(info.get("custom_data") or {})
    except yaml.YAMLError as exc:
        raise BadBag(f"{meta}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except (KeyError, TypeError, AttributeError, ValueError):  # valid YAML of another shape
        raise BadBag(f"{meta}: not a rosbag2 metadata file (no rosbag2_bagfile_information mapping)") from None


def find_bags(folder: str | Path) -> list[Path]:
    """The rosbag2 bags under ``folder`` (itself, or its sub-folders holding a metadata.yaml), sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no such folder: {folder}")
    if (folder / "metadata.yaml").is_file() and not folder.name.endswith(PARTIAL_SUFFIX):
        return [folder]
    bags = sorted(p.parent for p in folder.glob("*/metadata.yaml") if not p.parent.name.endswith(PARTIAL_SUFFIX))
    if not bags and not unfinished_bag_folders(folder):
        raise FileNotFoundError(f"no rosbag2 bags (sub-folders with a metadata.yaml) in {folder}")
    return bags


PARTIAL_SUFFIX = ".partial"
"""The recorder writes a bag into ``<name>.partial/`` and renames it when complete."""


def unfinished_bag_folders(folder: str | Path) -> list[Path]:
    """Bags a killed recorder left: ``*.partial`` folders, and folders with an .mcap but no metadata.yaml."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_dir() and (
        p.name.endswith(PARTIAL_SUFFIX) or (not (p / "metadata.yaml").exists() and any(p.glob("*.mcap")))))


@dataclass
class BagEpisode:
    """One episode read back from a bag."""

    path: Path
    metadata: dict
    """The bag's custom metadata (scenario, case_id, policy, outcome, ...)."""
    report: object | None
    """The :class:`~msg_adapters.EpisodeReport`, None if the bag is incomplete."""
    steps: list = field(default_factory=list)
    """The :class:`~msg_adapters.StepReport` s, in step order."""
    robot_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(T, 2) robot positions from ``/odom``, m."""
    humans: list = field(default_factory=list)
    """One (N, 5) array per ``/humans`` message."""
    goal: np.ndarray | None = None
    stamps_ns: list = field(default_factory=list)
    """Stamp of each ``/odom`` message."""
    humans_stamps_ns: list = field(default_factory=list)
    """Stamp of each ``/humans`` message."""
    counts: dict = field(default_factory=dict)
    """Messages per topic."""

    def record(self) -> EpisodeRecord:
        """The metrics' EpisodeRecord; ValueError if the bag misses steps or disagrees with its report."""
        r = self.report
        if r is None:
            raise ValueError(f"{self.path}: no {EPISODE_TOPIC} report (the episode did not finish)")
        numbers = [s.step for s in self.steps]
        if numbers != list(range(1, r.steps + 1)):
            raise ValueError(f"{self.path}: holds {len(numbers)} of the {r.steps} step reports of case {r.case_id}")
        rewards = [s.reward for s in self.steps]
        discomfort = sum(int(s.discomfort) for s in self.steps)
        if discomfort != r.discomfort_steps or float(sum(rewards)) != r.total_reward:
            raise ValueError(f"{self.path}: the step reports disagree with the episode report of case {r.case_id}")
        return EpisodeRecord(case_id=r.case_id, outcome=r.outcome, time=r.time, rewards=rewards,
                             discomfort_steps=discomfort, min_separations=[s.min_separation for s in self.steps],
                             social=self.social(r.time_step) if len(self.robot_xy) else None)

    def states(self, time_step: float) -> tuple[np.ndarray, np.ndarray, list]:
        """The robot's positions (K, 2), its velocities (K, 2) from them (the step that led to each state; 0 at the
        start) and the crowds (K arrays (N, 5)), one per stamp (a lockstep simulator may resend an unanswered state:
        its first message of every stamp is kept). Read with ``trajectory``."""
        robot_xy = self.robot_xy[first_per_stamp(self.stamps_ns)]
        humans = [self.humans[i] for i in first_per_stamp(self.humans_stamps_ns)]
        velocity = np.vstack([np.zeros((1, 2)), np.diff(robot_xy, axis=0) / time_step])
        return robot_xy, velocity, humans

    def social(self, time_step: float) -> dict | None:
        """The episode's social-navigation metrics (``crowd_sim_node.social``) from its :meth:`states`; None when
        the bag does not hold one state per step."""
        robot_xy, velocity, humans = self.states(time_step)
        steps = len(self.steps)
        if len(robot_xy) != steps + 1 or len(humans) != steps + 1 or self.goal is None or steps < 1:
            return None
        radius = float(self.metadata.get("robot_radius", SimConfig().robot_radius))
        return social_metrics(robot_xy, velocity, np.stack(humans), radius, np.asarray(self.goal)[:2], time_step)


def first_per_stamp(stamps: list[int]) -> list[int]:
    """Indices of the first message of every stamp (a lockstep simulator may resend an unanswered state)."""
    seen: set[int] = set()
    keep = []
    for i, stamp in enumerate(stamps):
        if stamp not in seen:
            seen.add(stamp)
            keep.append(i)
    return keep


def read_bag(path: str | Path, trajectory: bool = True) -> BagEpisode:
    """Read one episode bag (reports always; odometry, crowd and goal if ``trajectory``)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    path = Path(path)
    try:
        return _read_bag(path, trajectory, AnyReader)
    except AnyReaderError as exc:  # a cut or foreign .mcap / storage file
        raise BadBag(f"{path}: unreadable bag ({exc})") from None


def _read_bag(path: Path, trajectory: bool, AnyReader) -> BagEpisode:
    from msg_adapters import (EpisodeReport, StepReport, from_diagnostic_array, pointcloud_to_humans,
                              pose_stamped_to_goal, time_to_ns)

    wanted = {STEP_TOPIC, EPISODE_TOPIC} | ({ODOM_TOPIC, HUMANS_TOPIC, GOAL_TOPIC} if trajectory else set())
    episode = BagEpisode(path=path, metadata=custom_metadata(path), report=None)
    with AnyReader([path], default_typestore=typestore()) as reader:
        robot_xy = []
        connections = [c for c in reader.connections if c.topic in wanted]
        for c in reader.connections:
            episode.counts[c.topic] = episode.counts.get(c.topic, 0) + c.msgcount
        for conn, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == STEP_TOPIC:
                episode.steps.append(from_diagnostic_array(msg, StepReport))
            elif conn.topic == EPISODE_TOPIC:
                report = from_diagnostic_array(msg, EpisodeReport)
                if episode.report is not None and episode.report != report:
                    raise ValueError(f"{path}: holds more than one episode report")
                episode.report = report
            elif conn.topic == ODOM_TOPIC:
                robot_xy.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
                episode.stamps_ns.append(time_to_ns(msg.header.stamp))
            elif conn.topic == HUMANS_TOPIC:
                episode.humans.append(pointcloud_to_humans(msg)[0])
                episode.humans_stamps_ns.append(time_to_ns(msg.header.stamp))
            elif conn.topic == GOAL_TOPIC:
                episode.goal = pose_stamped_to_goal(msg)
    episode.steps.sort(key=lambda s: s.step)
    episode.robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    return episode


def bag_metrics(folder: str | Path, strict: bool = False) -> list[tuple[dict, list[EpisodeRecord], dict]]:
    """The paper's metrics of every finished episode under ``folder``.

    Bags that cannot count are skipped, each with its reason: an episode that did not finish (no episode
    report), a cut or unreadable file, a broken metadata.yaml, a folder a killed recorder left without
    metadata. ``strict`` raises :class:`BadBag` on the first of them instead.

    :return: one (key, records, metrics) per (policy, scenario, phase) group, where key holds those
        three, ``bags``, ``skipped`` (their count) and ``skipped_bags`` ([(path, message naming it)]).
    """
    groups: dict[tuple, dict] = {}
    skipped: list[tuple[str, str]] = []

    def skip(path: Path, reason: str) -> None:
        message = reason if str(path) in reason else f"{path}: {reason}"  # always names the bag
        if strict:
            raise BadBag(message)
        skipped.append((str(path), message))

    for path in unfinished_bag_folders(folder) if Path(folder).is_dir() else []:
        skip(path, "unfinished bag (the recorder was killed while writing it)")
    for path in find_bags(folder):
        try:
            ep = read_bag(path, trajectory=True)
            if ep.report is None:
                skip(path, "incomplete: the episode did not finish (no episode report)")
                continue
            record = ep.record()
        except BadBag as exc:
            if strict:
                raise
            skip(path, str(exc))
            continue
        except ValueError as exc:  # the bag's reports disagree with each other (ep.record)
            skip(path, str(exc))
            continue
        r = ep.report
        key = (ep.metadata.get("policy", "unknown"), r.scenario, r.phase)
        g = groups.setdefault(key, {"records": [], "config": (r.time_limit, r.time_step, r.v_pref)})
        if g["config"] != (r.time_limit, r.time_step, r.v_pref):
            raise ValueError(f"{path}: time limit/step/v_pref {(r.time_limit, r.time_step, r.v_pref)} differ from "
                             f"{g['config']} of the other {r.scenario} bags")
        g["records"].append(record)
    if not groups:
        reasons = "; ".join(message for _, message in skipped[:3])
        detail = f": {reasons}" if reasons else ""
        raise ValueError(f"no finished episodes in {folder} ({len(skipped)} bag(s) skipped{detail})")
    out = []
    for (policy, scenario, phase), g in sorted(groups.items()):
        time_limit, time_step, v_pref = g["config"]
        records = sorted(g["records"], key=lambda rec: rec.case_id)
        metrics = compute_metrics(records, time_limit, time_step, v_pref=v_pref)
        out.append(({"policy": policy, "scenario": scenario, "phase": phase, "bags": len(records),
                     "skipped": len(skipped), "skipped_bags": skipped}, records, metrics))
    return out


def format_report(groups: list[tuple[dict, list[EpisodeRecord], dict]]) -> str:
    lines = []
    for key, records, metrics in groups:
        ids = sorted(r.case_id for r in records)
        lines.append(f"{key['policy']} on {key['scenario']}, {key['phase']} cases {ids[0]}..{ids[-1]} "
                     f"({key['bags']} bags)")
        lines.append(format_table([(key["policy"], metrics)]))  # run time: N/A
        if "social" in metrics:
            lines.append(format_social(metrics["social"]))
    if groups and groups[0][0]["skipped"]:
        lines.append(f"skipped {groups[0][0]['skipped']} bag(s):")
        lines += [f"  {message}" for _, message in groups[0][0]["skipped_bags"]]
    return "\n".join(lines)
