"""Reading the recorder's bags without a ROS graph: episodes, trajectories and the paper's metrics.

Uses rosbags (``AnyReader``; the message definitions are taken from the bag) and the same
:mod:`msg_adapters` readers as the live nodes. :func:`bag_metrics` rebuilds each episode's
:class:`~crowd_sim_node.metrics.EpisodeRecord` from the ``/crowd_sim/step`` reports (exact float64
rewards) and the ``/crowd_sim/episode`` report, then calls the same
:func:`~crowd_sim_node.metrics.compute_metrics` as ``sg-dqn-nav evaluate``; the run time column is
N/A (a bag holds no decision timings).
"""
from __future__ import annotations

import io
import json
import shutil
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.metrics import EpisodeRecord, compute_metrics, format_table
from crowd_sim_node.social import format_social, social_metrics
from msg_adapters import topics

from .bag_yaml import fast_rosbags_yaml

# The topics a bag's episode is read from, as recorded in the root namespace (msg_adapters.topics holds the names).
STEP_TOPIC = "/" + topics.STEP
EPISODE_TOPIC = "/" + topics.EPISODE
ODOM_TOPIC = "/" + topics.ODOM
HUMANS_TOPIC = "/" + topics.HUMANS
GOAL_TOPIC = "/" + topics.GOAL
PLANNER_INFO_TOPIC = "/" + topics.PLANNER_INFO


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


def _rename_storage_in_metadata(metadata: Path, old: str, new: str) -> None:
    text = metadata.read_text()
    if old not in text:
        raise RuntimeError(f"{metadata} does not name its storage file {old}")
    metadata.write_text(text.replace(old, new))

class BagWriter:
    """One episode's rosbag2 MCAP bag while it is written: ``<output_dir>/<stem>.partial/`` (``<stem>_1``... if
    taken, a killed recorder's ``.partial`` included) holding its MCAP file, each :meth:`flush` writing the
    messages added since as a chunk of their own (what a SIGKILL leaves is readable up to its last chunk:
    :func:`cut_bag_messages`); :meth:`close` writes the MCAP summary and metadata.yaml and renames the folder
    to ``<stem>``."""

    def __init__(self, output_dir: Path, stem: str, fast_yaml: bool = True, replacing: Path | None = None,
                 known_metadata: dict[str, str] | None = None) -> None:
        """``replacing``: the open folder this bag replaces (:func:`repair_bags`): its name is free to take, and
        the bag is written beside it in ``<stem>.repairing/``. ``known_metadata``: what is known of the bag's
        metadata when it opens (the policy, from a ``/planner/info`` an earlier bag holds), kept in the open
        folder's ``OPEN_METADATA`` file for :func:`read_cut_bag` until :meth:`close` writes metadata.yaml."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        suffix = PARTIAL_SUFFIX if replacing is None else REPAIRING_SUFFIX
        path, n = output_dir / stem, 0
        while path.exists() or (path.with_name(path.name + PARTIAL_SUFFIX).exists()  # a killed recorder's is kept
                                and path.with_name(path.name + PARTIAL_SUFFIX) != replacing):
            n += 1
            path = output_dir / f"{stem}_{n}"
        self.path = path
        self.partial = path.with_name(path.name + suffix)
        self.messages = 0
        self._fast_yaml = fast_yaml
        self._writer = Writer(self.partial, version=9, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, object] = {}
        with fast_rosbags_yaml(fast_yaml):
            self._writer.open()
        if known_metadata:
            self.note_metadata(known_metadata)
        self.flush()  # the file's header: an open bag killed before its first chunk is an empty MCAP

    def note_metadata(self, known: dict[str, str]) -> None:
        """Keep ``known`` (what is known so far of the metadata :meth:`close` will write) in the open folder's
        ``OPEN_METADATA`` file, replacing what was there: what :func:`read_cut_bag` reads after a kill."""
        staged = self.partial / f"{OPEN_METADATA}.tmp"
        staged.write_text(json.dumps(known))
        staged.rename(self.partial / OPEN_METADATA)  # whole or absent after a kill

    def add(self, topic: str, type_name: str, qos, stamp_ns: int, raw: bytes) -> None:
        """One serialized message; ``qos`` (an rclpy QoSProfile) is its topic's offered QoS."""
        if topic not in self._connections:
            with fast_rosbags_yaml(self._fast_yaml):
                self._connections[topic] = self._writer.add_connection(
                    topic, type_name, typestore=typestore(), offered_qos_profiles=[rosbags_qos(qos)])
        self._writer.write(self._connections[topic], stamp_ns, raw)
        self.messages += 1

    def flush(self) -> None:
        """Write the messages added so far to the file as one chunk. rosbags 0.11's MCAP writer (pinned in
        requirements/constraints.txt) keeps its chunk in memory until it passes 1 MiB, more than an episode:
        its own ``close_chunk`` writes it, and the file's buffer is flushed to the OS (what a kill cannot undo)."""
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()

    def close(self, metadata: dict[str, str]) -> Path:
        """Write the summary and metadata.yaml, then rename the bag into place; returns its path."""
        for key, value in metadata.items():
            self._writer.set_custom_data(key, value)
        with fast_rosbags_yaml(self._fast_yaml):
            self._writer.close()
        (self.partial / OPEN_METADATA).unlink(missing_ok=True)
        # rosbags names the storage file after its folder: keep the bag self-consistent after the rename
        (self.partial / f"{self.partial.name}.mcap").rename(self.partial / f"{self.path.name}.mcap")
        _rename_storage_in_metadata(self.partial / "metadata.yaml", f"{self.partial.name}.mcap",
                                    f"{self.path.name}.mcap")
        self.partial.rename(self.path)
        return self.path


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
OPEN_METADATA = "open_metadata.json"
"""In an open bag's folder: the metadata known when it opened (:class:`BagWriter`), removed on close."""
"""The recorder writes a bag into ``<name>.partial/`` and renames it when complete."""
REPAIRING_SUFFIX = ".repairing"
"""``bag-repair`` writes the bag that replaces ``<name>.partial/`` into ``<name>.repairing/`` (removed if stale)."""


def unfinished_bag_folders(folder: str | Path) -> list[Path]:
    """Bags a killed recorder left: ``*.partial`` folders, and folders with an .mcap but no metadata.yaml."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.endswith(REPAIRING_SUFFIX) and (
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
    cut: bool = False
    """Read from a bag a killed recorder left open (no summary, no metadata.yaml), up to its last whole chunk."""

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
    """Read one episode bag (reports always; odometry, crowd and goal if ``trajectory``). A folder a killed
    recorder left (``.partial``, or an .mcap without metadata.yaml) is read with :func:`read_cut_bag`."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    path = Path(path)
    if _is_unfinished(path):
        return read_cut_bag(path, trajectory)
    episode = BagEpisode(path=path, metadata=custom_metadata(path), report=None)
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            for c in reader.connections:
                episode.counts[c.topic] = episode.counts.get(c.topic, 0) + c.msgcount
            connections = [c for c in reader.connections if c.topic in _wanted(trajectory)]
            _fill(episode, ((conn.topic, reader.deserialize(raw, conn.msgtype))
                            for conn, _, raw in reader.messages(connections=connections)))
    except AnyReaderError as exc:  # a cut or foreign .mcap / storage file
        raise BadBag(f"{path}: unreadable bag ({exc})") from None
    return episode


def _wanted(trajectory: bool) -> set[str]:
    return {STEP_TOPIC, EPISODE_TOPIC} | ({ODOM_TOPIC, HUMANS_TOPIC, GOAL_TOPIC} if trajectory else set())


def _fill(episode: BagEpisode, messages) -> None:
    """Fill ``episode`` from its (topic, deserialized message) pairs, in time order."""
    from msg_adapters import (EpisodeReport, StepReport, from_diagnostic_array, pointcloud_to_humans,
                              pose_stamped_to_goal, time_to_ns)

    robot_xy = []
    for topic, msg in messages:
        if topic == STEP_TOPIC:
            episode.steps.append(from_diagnostic_array(msg, StepReport))
        elif topic == EPISODE_TOPIC:
            report = from_diagnostic_array(msg, EpisodeReport)
            if episode.report is not None and episode.report != report:
                raise ValueError(f"{episode.path}: holds more than one episode report")
            episode.report = report
        elif topic == ODOM_TOPIC:
            robot_xy.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
            episode.stamps_ns.append(time_to_ns(msg.header.stamp))
        elif topic == HUMANS_TOPIC:
            episode.humans.append(pointcloud_to_humans(msg)[0])
            episode.humans_stamps_ns.append(time_to_ns(msg.header.stamp))
        elif topic == GOAL_TOPIC:
            episode.goal = pose_stamped_to_goal(msg)
    episode.steps.sort(key=lambda s: s.step)
    episode.robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)


def _is_unfinished(path: Path) -> bool:
    return path.name.endswith(PARTIAL_SUFFIX) or (not (path / "metadata.yaml").exists() and any(path.glob("*.mcap")))


@dataclass(frozen=True)
class RawMessage:
    topic: str
    msgtype: str
    stamp_ns: int
    raw: bytes


def _whole_records(data: bytes) -> bytes:
    """The longest prefix of an MCAP file that ends at a record boundary (what a kill mid-write leaves after
    the last whole chunk is cut off)."""
    magic = b"\x89MCAP0\r\n"
    if len(data) < len(magic) and magic.startswith(data):
        return b""  # killed as the file was being created
    if not data.startswith(magic):
        raise BadBag("not an MCAP file (no magic)")
    end = offset = len(magic)
    while offset + 9 <= len(data):
        length = int.from_bytes(data[offset + 1:offset + 9], "little")
        if offset + 9 + length > len(data):
            break
        offset += 9 + length
        end = offset
    return data[:end]


def cut_bag_messages(path: str | Path) -> list[RawMessage]:
    """The messages of a bag a killed recorder left open: its MCAP file read record by record up to the last
    whole one (every chunk the recorder flushed), in stamp order. :raises BadBag: no single .mcap, not MCAP."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise BadBag(f"{path}: expected one .mcap file, found {len(files)}")
    try:
        data = _whole_records(files[0].read_bytes())
    except FileNotFoundError:  # closed (renamed) while it was being read: it is a bag now
        raise BadBag(f"{path}: closed while it was being read (read the folder again)") from None
    except BadBag as exc:
        raise BadBag(f"{files[0]}: {exc}") from None
    if not data:
        return []
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages = []
    records = StreamReader(io.BytesIO(data)).records
    try:
        for record in records:
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
            elif isinstance(record, Message) and record.channel_id in channels:
                topic, msgtype = channels[record.channel_id]
                messages.append(RawMessage(topic, msgtype, record.log_time, record.data))
    except EndOfFile:  # the end of the whole records (a file that was never closed has no footer)
        pass
    messages.sort(key=lambda m: m.stamp_ns)  # stable: file order within a stamp
    return messages


def _open_metadata(path: Path) -> dict[str, str]:
    """The ``OPEN_METADATA`` of an open bag folder ({} if it has none, or one not written by the recorder)."""
    file = path / OPEN_METADATA if path.is_dir() else path.parent / OPEN_METADATA
    try:
        known = json.loads(file.read_text())
    except FileNotFoundError:
        return {}
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BadBag(f"{file}: unreadable ({exc})") from exc
    if not isinstance(known, dict) or not all(isinstance(v, str) for v in known.values()):
        raise BadBag(f"{file}: not the recorder's metadata (a JSON object of strings)")
    return known


def read_cut_bag(path: str | Path, trajectory: bool = True) -> BagEpisode:
    """An episode from a bag a killed recorder left open (:func:`cut_bag_messages`); its metadata rebuilt from
    its reports (``outcome`` ``cut`` if the episode report is not in it), its ``/planner/info`` and what the
    recorder knew when it opened the bag (``OPEN_METADATA``: the policy, from an earlier bag's info)."""
    from msg_adapters import diagnostic_values

    path = Path(path)
    messages = cut_bag_messages(path)
    episode = BagEpisode(path=path, metadata={}, report=None, cut=True)
    for m in messages:
        episode.counts[m.topic] = episode.counts.get(m.topic, 0) + 1
    store = typestore()
    known = _open_metadata(path)
    policy = known.get("policy", "unknown")
    wanted = _wanted(trajectory)
    decoded = []
    for m in messages:
        if m.topic in wanted:
            decoded.append((m.topic, store.deserialize_cdr(m.raw, m.msgtype)))
        elif m.topic == PLANNER_INFO_TOPIC:
            policy = diagnostic_values(store.deserialize_cdr(m.raw, m.msgtype), "planner").get("policy", policy)
    _fill(episode, decoded)
    first = episode.report or (episode.steps[0] if episode.steps else None)
    episode.metadata = {**known, "policy": policy, "outcome": episode.report.outcome if episode.report else "cut"}
    if first is not None:
        episode.metadata.update(scenario=first.scenario, phase=first.phase, case_id=str(first.case_id))
    return episode


def repair_bags(folder: str | Path) -> list[tuple[Path, Path, str]]:
    """Close every bag a killed recorder left open under ``folder`` into an ordinary bag: its messages up to
    the last whole chunk, the metadata :func:`read_cut_bag` rebuilds (``outcome`` ``cut`` for an episode that
    did not finish) plus ``repaired: true``, each topic's offered QoS from :mod:`msg_adapters.topics`; the
    open folder is removed once the new bag is in place.

    :return: (open folder, new bag, outcome) for each; :raises BadBag: on a folder that cannot be read
        (nothing is changed for it or after it).
    """
    from rclpy.qos import QoSProfile

    out = []
    by_name = {"/" + spec.name: spec for spec in topics.TOPICS.values()}
    for stale in Path(folder).glob(f"*{REPAIRING_SUFFIX}"):  # a repair that was itself killed
        shutil.rmtree(stale)
    for path in unfinished_bag_folders(folder):
        messages = cut_bag_messages(path)
        meta = read_cut_bag(path, trajectory=False).metadata
        stem = path.name.removesuffix(PARTIAL_SUFFIX)
        writer = BagWriter(path.parent, stem, replacing=path)
        for m in messages:
            spec = by_name.get(m.topic)
            writer.add(m.topic, m.msgtype, spec.qos if spec else QoSProfile(depth=10), m.stamp_ns, m.raw)
        writer.flush()
        bag = writer.close({**meta, "repaired": "true"})  # (a folder without metadata.yaml keeps its name: _1)
        shutil.rmtree(path)
        out.append((path, bag, meta["outcome"]))
    return out


def bag_metrics(folder: str | Path, strict: bool = False) -> list[tuple[dict, list[EpisodeRecord], dict]]:
    """The paper's metrics of every finished episode under ``folder``.

    A bag a killed recorder left open (``.partial``) counts when its episode report and every step report
    are in it (the kill came while its bag waited to be closed; listed as ``recovered``). Bags that cannot
    count are skipped, each with its reason: the episode in progress at a kill (cut), an episode that did not
    finish (no episode report), an unreadable file, a broken metadata.yaml. ``strict`` raises
    :class:`BadBag` on the first unreadable one instead.

    :return: one (key, records, metrics) per (policy, scenario, phase) group, where key holds those
        three, ``bags`` (how many counted), ``counted_bags`` (their paths, sorted), ``skipped`` (their count),
        ``skipped_bags`` ([(path, message naming it)]) and
        ``recovered`` (the same, for the open bags that counted).
    """
    groups: dict[tuple, dict] = {}
    skipped: list[tuple[str, str]] = []

    def skip(path: Path, reason: str) -> None:
        message = reason if str(path) in reason else f"{path}: {reason}"  # always names the bag
        if strict:
            raise BadBag(message)
        skipped.append((str(path), message))

    recovered: list[tuple[str, str]] = []
    unfinished = unfinished_bag_folders(folder) if Path(folder).is_dir() else []
    for path in [*find_bags(folder), *unfinished]:
        try:
            ep = read_bag(path, trajectory=True)
            if ep.report is None and ep.cut:
                skip(path, f"cut: the recorder was killed during this episode (case {ep.metadata.get('case_id', '?')}, "
                           f"{len(ep.steps)} step(s) readable; `sg-dqn-nav bag-repair` closes it)")
                continue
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
        if ep.cut:
            recovered.append((str(path), f"{path}: left open by a killed recorder; its episode (case "
                                         f"{ep.report.case_id}) is whole and counted"))
        r = ep.report
        key = (ep.metadata.get("policy", "unknown"), r.scenario, r.phase)
        g = groups.setdefault(key, {"records": [], "paths": [], "config": (r.time_limit, r.time_step, r.v_pref)})
        if g["config"] != (r.time_limit, r.time_step, r.v_pref):
            raise ValueError(f"{path}: time limit/step/v_pref {(r.time_limit, r.time_step, r.v_pref)} differ from "
                             f"{g['config']} of the other {r.scenario} bags")
        g["records"].append(record)
        g["paths"].append(str(path))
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
                     "counted_bags": sorted(g["paths"]), "skipped": len(skipped), "skipped_bags": skipped,
                     "recovered": recovered}, records, metrics))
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
    if groups and groups[0][0]["recovered"]:
        lines.append(f"recovered {len(groups[0][0]['recovered'])} bag(s):")
        lines += [f"  {message}" for _, message in groups[0][0]["recovered"]]
    if groups and groups[0][0]["skipped"]:
        lines.append(f"skipped {groups[0][0]['skipped']} bag(s):")
        lines += [f"  {message}" for _, message in groups[0][0]["skipped_bags"]]
    return "\n".join(lines)
