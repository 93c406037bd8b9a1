"""``recorder``: writes the crowd-navigation topics to rosbag2 MCAP bags, one bag per episode.

Subscribes, with ``raw=True`` (the serialized bytes go to the bag untouched), to every topic in
``topics`` (default :data:`msg_adapters.topics.RECORDED_TOPICS`: ``/clock``, ``/odom``, ``/humans``,
``/goal_pose``, ``/crowd_sim/markers``, ``/crowd_sim/step``, ``/crowd_sim/episode``, ``/cmd_vel``,
``/planner/info``), each with its publisher's QoS profile from :mod:`msg_adapters.topics` and a
history depth of at least 1000. Publishes nothing.

**Splitting.** Every message is filed by its sim-time stamp: the header stamp read from the raw CDR
(:func:`msg_adapters.stamp_from_cdr`), or, for messages without one (``/cmd_vel``), the stamp of the last
``/clock`` *published* before it (by the DDS source timestamps, so a recorder that fell behind and takes a
backlog of several topics in any order still files each command under the state it answers; across hosts
this assumes synchronised clocks). Such a message waits until a later ``/clock`` has arrived (or the bag is
written); with ``/clock`` not recorded (or none received yet) it is filed under the node clock at arrival.
A stamped message identical to the previous one on its topic (a lockstep simulator's resend of an
unanswered state) is dropped. An ``/crowd_sim/episode`` report closes the episode whose messages are
stamped up to its ``end_ns``. Since messages of different topics may arrive in any order, the bag is
written once the episode is complete (every step report received, ``/clock``, ``/odom``, ``/humans`` seen
up to ``end_ns`` (markers, throttled for display, are not awaited), the next episode begun, a command
published after the next episode's first ``/clock`` received if ``/cmd_vel`` has a publisher, and the
policy known if a planner publishes ``/planner/info``), or ``split_grace`` wall seconds after the report,
or at shutdown. Messages stamped later wait for the next episode's bag.

**Bags.** ``<output_dir>/<scenario>_<phase>_case<id>/`` (``_1``, ``_2``... if taken), written with
rosbags ``Writer(version=9, storage_plugin=MCAP)``, readable by Jazzy's ``ros2 bag``, rosbags and the
``mcap`` reader. Custom metadata: ``scenario``, ``phase``, ``case_id``, ``episode``, ``policy``
(parameter ``policy``, else from ``/planner/info``), ``outcome`` (``incomplete`` for what was
still open at shutdown), ``time``, ``steps``, ``recorder``.

Each bag is written into ``<name>.partial/`` and renamed into place when complete, so a bag folder is
whole or absent; an episode leaves the queue only once its bag is in place (a Ctrl-C during a write does
not lose it). On SIGINT/SIGTERM the recorder first takes what the middleware still holds (until 20 ms
pass without a message and no reported episode is known to lack messages, at most 5 s), then writes
everything received (incomplete episode included) and exits 0. A SIGKILL loses what was not yet written
and may leave a ``.partial`` folder, which ``bag-metrics`` reports.
"""
from __future__ import annotations

import bisect
import shutil
import signal
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from msg_adapters import (EpisodeReport, StepReport, diagnostic_values, from_diagnostic_array, has_stamp,
                          stamp_from_cdr)
from msg_adapters import topics as T

from .. import __version__
from .bag_yaml import fast_rosbags_yaml
from .bags import PARTIAL_SUFFIX, rosbags_qos, typestore
from ..schema import require_positive
from .params import declare_params_or_destroy, params_from
from .spin import run_node

CLOCKS_KEPT = 4096
"""/clock messages kept to file commands by (~17 min of sim time at 0.25 s; an episode waits at most split_grace)."""


def _rename_storage_in_metadata(metadata: Path, old: str, new: str) -> None:
    text = metadata.read_text()
    if old not in text:
        raise RuntimeError(f"{metadata} does not name its storage file {old}")
    metadata.write_text(text.replace(old, new))

CONFIG_HEADER = """\
recorder node (sg_dqn_nav/ros/recorder_node.py): the declared defaults, generated from RecorderSettings
(python -m sg_dqn_nav.ros.config_files --write config).
"""


@dataclass(frozen=True)
class RecorderSettings:
    """The recorder node's parameters (the one schema: ROS parameters and config/recorder.yaml come from here)."""

    output_dir: str = "bags"
    """folder for the bags (created if missing); one sub-folder per episode"""
    policy: str = ""
    """policy name for the bags' metadata; '' = read it from /planner/info"""
    topics: tuple[str, ...] = tuple(T.RECORDED_TOPICS)
    """topics to record (names of msg_adapters.topics.TOPICS)"""
    split_grace: float = 5.0
    """wall seconds after an episode report before its bag is written even if some of its messages are still
    missing (longer than Fast DDS's 3 s heartbeat, on which a reader that stalled gets what it missed)"""
    enable_stamped_cmd_vel: bool = False
    """record /cmd_vel as geometry_msgs/TwistStamped (a planner with enable_stamped_cmd_vel); its commands are then
    filed by their stamps"""
    fast_bag_yaml: bool = True
    """write the bags' metadata.yaml and QoS strings with sg_dqn_nav.ros.bag_yaml (the same documents, about
    5x faster a bag than rosbags' ruamel.yaml); false = rosbags' own ruamel.yaml"""

    def __post_init__(self) -> None:
        if not self.topics or not all(t in T.TOPICS for t in self.topics):
            raise ValueError(f"topics must be a non-empty subset of {sorted(T.TOPICS)}, got {list(self.topics)}")
        require_positive("split_grace", self.split_grace)


PARAMS = params_from(RecorderSettings)


@dataclass(order=True)
class _Message:
    stamp_ns: int
    seq: int
    topic: str = field(compare=False)
    type_name: str = field(compare=False)
    qos: QoSProfile = field(compare=False)
    raw: bytes = field(compare=False)


@dataclass
class _Closing:
    report: EpisodeReport
    since_ns: int
    """Steady-clock arrival of the report."""


@contextmanager
def _signals_deferred():
    """Hold SIGINT/SIGTERM while a bag is being closed (a second Ctrl-C must not corrupt it)."""
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class RecorderNode(Node):
    """Records the episode topics into one MCAP bag per episode (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        self.p = p = declare_params_or_destroy(self, PARAMS)
        self.output_dir = Path(p.output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.bags: list[Path] = []
        """Every bag written so far, in order."""
        self._pending: list[_Message] = []
        self._closing: list[_Closing] = []
        self._seq = 0
        self._received = 0
        self._clock_sources: list[tuple[int, int]] = []
        """(DDS source timestamp, sim stamp) of the latest /clock messages received (CLOCKS_KEPT to twice that)."""
        self._unstamped: list[tuple[int, _Message]] = []
        """Messages without a header (source timestamp, message with stamp -1), waiting for a later /clock."""
        self._unstamped_source: dict[str, int] = {}
        """Per topic without a header: the source timestamp of its latest message."""
        self._specs = {name: T.cmd_vel_spec(p.enable_stamped_cmd_vel) if name == T.CMD_VEL else T.TOPICS[name]
                       for name in p.topics}
        self._headerless = {name for name in p.topics if not has_stamp(self._specs[name].type_name)}
        """The recorded topics whose type has no stamp (``/cmd_vel``)."""
        self._last_raw: dict[str, bytes] = {}  # the last message per topic, to drop resends
        self._episodes_written = 0
        self.steps_received = 0
        """Step reports received so far (over all episodes)."""
        self._high_water: dict[str, int] = {}
        self._policy = p.policy
        self._last_step_raw: bytes | None = None
        """The latest step report, parsed only if an incomplete bag needs its scenario and case."""
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._names = {}
        for name in p.topics:
            spec = self._specs[name]
            resolved = self.resolve_topic_name(name)
            self._names[name] = resolved
            qos = QoSProfile(history=spec.qos.history, depth=max(spec.qos.depth, T.RECORD_DEPTH),
                             reliability=spec.qos.reliability, durability=spec.qos.durability)
            self.create_subscription(spec.msg_type, name, partial(self._on_message, name, resolved, spec.qos),
                                     qos, raw=True)
        self.create_timer(0.2, self._on_timer, clock=self._wall)
        self.get_logger().info(f"recording {len(p.topics)} topics into {self.output_dir.resolve()}")

    # ------------------------------------------------------------ receiving
    def _on_message(self, name: str, resolved: str, qos: QoSProfile, raw: bytes, info: dict) -> None:
        self._received += 1
        spec = self._specs[name]
        try:
            stamp = stamp_from_cdr(raw, spec.type_name)
        except ValueError as exc:
            self.get_logger().warn(f"{resolved}: {exc}; filed by the /clock before it", throttle_duration_sec=5.0)
            stamp = None
        if name == T.CLOCK and stamp is not None:
            if self._clock_sources and stamp < self._clock_sources[-1][1]:
                self.get_logger().warn("/clock went back (simulator restarted?): closing what was recorded")
                self._write_all()
                self._high_water.clear()
                self._clock_sources.clear()  # the waiting commands were filed by _write_all
                self._unstamped_source.clear()
            self._clock_sources.append((info["source_timestamp"], stamp))
            if len(self._clock_sources) > 2 * CLOCKS_KEPT:
                del self._clock_sources[:-CLOCKS_KEPT]
            self._file_unstamped()
        if stamp is None and self._clock_sources:
            self._seq += 1
            self._unstamped.append((info["source_timestamp"],
                                    _Message(-1, self._seq, resolved, spec.type_name, qos, bytes(raw))))
            if name not in self._unstamped_source and name not in self._high_water:  # once per topic
                self.get_logger().info(f"first message ({resolved}, filed by /clock)")
            if name in self._headerless:
                self._unstamped_source[name] = info["source_timestamp"]
            self._file_unstamped()
            self._finalize()
            return
        if stamp is None:
            stamp = self.get_clock().now().nanoseconds
        elif self._last_raw.get(name) == raw:
            return  # a lockstep simulator's resend of an unanswered state
        self._last_raw[name] = bytes(raw)
        if name not in self._high_water:  # once per topic
            self.get_logger().info(f"first message ({resolved}, t = {stamp / 1e9:.2f} s)")
        self._high_water[name] = max(stamp, self._high_water.get(name, -1))
        self._seq += 1
        self._pending.append(_Message(stamp, self._seq, resolved, spec.type_name, qos, bytes(raw)))
        if name == T.STEP:
            self.steps_received += 1
            self._last_step_raw = self._pending[-1].raw
        elif name in (T.EPISODE, T.PLANNER_INFO):
            self._parse_report(name, raw)
        self._finalize()

    def _file_unstamped(self, force: bool = False) -> None:
        """Give each waiting message without a header the stamp of the last /clock published before it, once a
        /clock published after it has arrived (every clock before it has then arrived too: one topic is
        delivered in order), or at once if ``force`` (a bag is being written: what has not arrived by then is
        not coming)."""
        if not self._unstamped:
            return
        waiting = []
        for source_ns, message in self._unstamped:
            if not force and self._clock_sources[-1][0] <= source_ns:
                waiting.append((source_ns, message))
                continue
            before = bisect.bisect_right(self._clock_sources, source_ns, key=lambda c: c[0]) - 1  # -1: before all
            message.stamp_ns = self._clock_sources[max(before, 0)][1]
            self._pending.append(message)
        self._unstamped = waiting

    def _commands_in(self, closing: _Closing) -> bool:
        """Every topic without a header (``/cmd_vel``) that is still published has delivered a message published
        after the first /clock past the episode's end, so all its messages of the episode are in (one topic is
        delivered in order). The next episode's first state does not say so: a recorder that fell behind takes
        the backlogs of the topics in any order, and filed the last commands of an episode into the next bag."""
        if T.CLOCK not in self._names or self._unstamped_after(None):
            return True  # filed by arrival (no /clock recorded), or nobody publishes them
        boundary = self._clock_after(closing.report.end_ns)
        return boundary is not None and self._unstamped_after(boundary)

    def _commands_owed(self, closing: _Closing) -> bool:
        """The next episode's first /clock has arrived and some topic without a header, still published, has
        not yet delivered a message published after it."""
        boundary = self._clock_after(closing.report.end_ns)
        return boundary is not None and not self._unstamped_after(boundary)

    def _clock_after(self, end_ns: int) -> int | None:
        """Source timestamp of the first /clock received stamped after ``end_ns``, or None."""
        after_end = bisect.bisect_right(self._clock_sources, end_ns, key=lambda c: c[1])
        return self._clock_sources[after_end][0] if after_end < len(self._clock_sources) else None

    def _unstamped_after(self, source_ns: int | None) -> bool:
        """Each topic without a header has no publisher or has delivered a message published after
        ``source_ns`` (None: only the first)."""
        return all(self.count_publishers(self._names[name]) == 0
                   or (source_ns is not None and self._unstamped_source.get(name, -1) > source_ns)
                   for name in self._headerless)

    @property
    def known_gaps(self) -> bool:
        """Some reported episode is known to lack messages that are on their way: step reports or states short
        of its report, or commands published before the next episode's first /clock. The drain at SIGINT goes on
        while this holds (Fast DDS resends what a stalled reader missed on its writers' ~3 s heartbeats)."""
        return any(not self._has_all(closing) or self._commands_owed(closing) for closing in self._closing)

    def _parse_report(self, name: str, raw: bytes) -> None:
        try:
            msg = deserialize_message(raw, DiagnosticArray)
            if name == T.EPISODE:
                report = from_diagnostic_array(msg, EpisodeReport)
                self._closing.append(_Closing(report, self._wall.now().nanoseconds))
            elif not self.p.policy:
                self._policy = diagnostic_values(msg, "planner").get("policy", self._policy)
        except ValueError as exc:
            self.get_logger().warn(f"unreadable {name} report ({exc}); recorded anyway", throttle_duration_sec=5.0)

    def _last_step_report(self) -> StepReport | None:
        """The latest step report, or None if there is none or it cannot be read (warned)."""
        if self._last_step_raw is None:
            return None
        try:
            return from_diagnostic_array(deserialize_message(self._last_step_raw, DiagnosticArray), StepReport)
        except ValueError as exc:
            self.get_logger().warn(f"unreadable step report ({exc}): the open episode's bag is named unknown")
            return None

    def _on_timer(self) -> None:
        self._finalize()

    @property
    def messages_received(self) -> int:
        """Messages taken from the middleware so far (resends included)."""
        return self._received

    @property
    def episodes_received(self) -> int:
        """Finished episodes whose messages have all arrived (written or about to be)."""
        return self._episodes_written + sum(1 for c in self._closing if self._has_all(c))

    # ------------------------------------------------------------- writing
    def _complete(self, closing: _Closing) -> bool:
        """The episode's messages are in and the next episode has begun (so the command answering
        the terminal state, stamped ``<= end_ns``, has arrived: a lockstep simulator waits for it
        before publishing the next state)."""
        r = closing.report
        begun = any(self._high_water.get(name, -1) > r.end_ns for name in (T.CLOCK, T.ODOM))
        return begun and self._has_all(closing) and self._commands_in(closing) and self._policy_known()

    def _policy_known(self) -> bool:
        """The bag's ``policy`` metadata is known: the parameter, a ``/planner/info`` received, or no planner
        publishing one. A lockstep simulator starts once /odom has its subscribers, which says nothing about
        the recorder having matched the planner's latched info: under load a fast first episode ended before
        it arrived and its bag said "unknown". Waiting is bounded by ``split_grace``."""
        if self._policy or T.PLANNER_INFO not in self._names:
            return True
        return self.count_publishers(self._names[T.PLANNER_INFO]) == 0

    def _has_all(self, closing: _Closing) -> bool:
        """Every step report and state of the episode arrived (delivery on one topic is in order,
        so a topic seen up to ``end_ns`` has delivered everything stamped before). Markers are not
        awaited: they are a display topic throttled by the publisher's wall-clock period, so a fast
        episode's last marker may be its first state's, and waiting for one at ``end_ns`` held the
        last bag of every recording for ``split_grace`` and flagged it as missing messages."""
        r = closing.report
        for name in (T.CLOCK, T.ODOM, T.HUMANS):
            if name in self._high_water and self._high_water[name] < r.end_ns:
                return False
        if T.STEP in self._names:
            steps = sum(1 for m in self._pending
                        if m.topic == self._names[T.STEP] and r.start_ns < m.stamp_ns <= r.end_ns)
            if steps < r.steps:
                return False
        return True

    def _finalize(self, force: bool = False) -> None:
        """Write the bags of the reported episodes that are complete (all of them if ``force``)."""
        while self._closing:
            closing = self._closing[0]
            late = self._wall.now().nanoseconds - closing.since_ns > self.p.split_grace * 1e9
            if not (force or late or self._complete(closing)):
                return
            if force or late:
                self._file_unstamped(force=True)
            if not self._has_all(closing):
                self._say(f"case {closing.report.case_id}: some of its step reports or states never arrived; "
                          "writing the bag without them", warn=True)
            r = closing.report
            mine = [m for m in self._pending if m.stamp_ns <= r.end_ns]
            # The episode leaves the queue only once its bag is in place: a write interrupted by Ctrl-C
            # (KeyboardInterrupt) leaves it queued, and close() writes it again.
            self._write(mine, r.scenario, r.phase, r.case_id, {
                "episode": str(r.episode), "outcome": r.outcome, "time": repr(r.time), "steps": str(r.steps)})
            self._closing.pop(0)
            self._pending = [m for m in self._pending if m.stamp_ns > r.end_ns]
            self._episodes_written += 1

    def close(self) -> list[Path]:
        """Write everything received: reported episodes, then the open one as ``incomplete``."""
        with _signals_deferred():
            self._write_all()
        return self.bags

    def _write_all(self) -> None:
        self._file_unstamped(force=True)
        self._finalize(force=True)
        if self._pending:
            step = self._last_step_report()
            scenario, phase, case = (step.scenario, step.phase, step.case_id) if step else ("unknown", "", -1)
            self._write(self._pending, scenario, phase, case, {"outcome": "incomplete"})
            self._pending = []

    def _write(self, messages: list[_Message], scenario: str, phase: str, case_id: int, extra: dict) -> None:
        """Write one bag into ``<name>.partial/`` and rename it into place when complete, so that a bag
        folder is either whole or absent; a ``.partial`` folder is what a kill during the write leaves
        (``bag-metrics`` reports it)."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        stem = f"{scenario}_{phase}_case{case_id:04d}" if case_id >= 0 else "unknown_episode"
        path, n = self.output_dir / stem, 0
        while path.exists():
            n += 1
            path = self.output_dir / f"{stem}_{n}"
        partial = path.with_name(path.name + PARTIAL_SUFFIX)
        if partial.exists():  # left by a write of this episode that was interrupted
            shutil.rmtree(partial)
        writer = Writer(partial, version=9, storage_plugin=StoragePlugin.MCAP)
        with fast_rosbags_yaml(self.p.fast_bag_yaml):
            writer.open()
            try:
                connections = {}
                for m in sorted(messages):
                    if m.topic not in connections:
                        connections[m.topic] = writer.add_connection(
                            m.topic, m.type_name, typestore=typestore(), offered_qos_profiles=[rosbags_qos(m.qos)])
                    writer.write(connections[m.topic], m.stamp_ns, m.raw)
                meta = {"scenario": scenario, "phase": phase, "case_id": str(case_id),
                        "policy": self._policy or "unknown", "recorder": f"sg_dqn_nav {__version__}", **extra}
                for key, value in meta.items():
                    writer.set_custom_data(key, value)
            finally:
                writer.close()
        # rosbags names the storage file after its folder: keep the bag self-consistent after the rename
        (partial / f"{partial.name}.mcap").rename(partial / f"{path.name}.mcap")
        _rename_storage_in_metadata(partial / "metadata.yaml", f"{partial.name}.mcap", f"{path.name}.mcap")
        partial.rename(path)
        self.bags.append(path)
        self._say(f"wrote {path} ({len(messages)} messages, {extra.get('outcome')})")

    def _say(self, line: str, warn: bool = False) -> None:
        if self.context.ok() and warn:  # (rclpy wants one severity per call site)
            self.get_logger().warn(line)
        elif self.context.ok():
            self.get_logger().info(line)
        else:  # closing after Ctrl-C: the context (and /rosout) is gone
            print(f"[{'WARN' if warn else 'INFO'}] [recorder]: {line}", file=sys.stderr)


DRAIN_S = 5.0
"""At SIGINT/SIGTERM: take the queued messages (until 20 ms pass without one and no reported episode is known
to lack messages), at most this long."""


def main(args: list[str] | None = None) -> int:
    return run_node("recorder", RecorderNode, args, on_exit=lambda node: node.close(),
                    drain=(lambda node: node.messages_received, lambda node: node.known_gaps, DRAIN_S))


if __name__ == "__main__":
    sys.exit(main())
