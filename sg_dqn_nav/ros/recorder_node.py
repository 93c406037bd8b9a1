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
unanswered state) is dropped. An episode is the stretch of sim time after the previous episode's terminal
state up to its own: the ``/crowd_sim/step`` reports (one topic, delivered in order) say where each ends (a
terminal outcome) and where the next begins (each step report's stamp less its episode time is its episode's
start, so a dropped terminal step report does not merge two episodes), and the ``/crowd_sim/episode`` report
closes it.

**Written as they arrive.** Each episode's bag is opened at its first step report, and its messages are
written into it as they come, each batch (up to the step report before the latest, so the states of the
latest step, which may still be on their way, go into the next batch) flushed to the file as an MCAP chunk
of its own. The bag is closed (the MCAP summary, metadata.yaml) and renamed into place once the episode is
complete (every step report received, ``/clock``, ``/odom``, ``/humans`` seen up to its ``end_ns``
(markers, throttled for display, are not awaited), the next episode begun, a command published after the
next episode's first ``/clock`` received if ``/cmd_vel`` has a publisher, and the policy known if a planner
publishes ``/planner/info``), or ``split_grace`` wall seconds after its report, or at shutdown. A message
that arrives after its episode's bag was closed goes into a ``late_messages`` bag (warned), never another
episode's. Without
``/crowd_sim/step`` in ``topics`` an episode is held in memory until its episode report.

**Bags.** ``<output_dir>/<scenario>_<phase>_case<id>/`` (``_1``, ``_2``... if taken), written with
rosbags ``Writer(version=9, storage_plugin=MCAP)``, readable by Jazzy's ``ros2 bag``, rosbags and the
``mcap`` reader. Custom metadata: ``scenario``, ``phase``, ``case_id``, ``episode``, ``policy``
(parameter ``policy``, else from ``/planner/info``), ``outcome`` (``incomplete`` for what was
still open at shutdown), ``time``, ``steps``, ``recorder``.

While it is recorded a bag is ``<name>.partial/``, renamed when closed, so a bag folder is whole or marked
partial. On SIGINT/SIGTERM the recorder first takes what the middleware still holds (until 20 ms pass
without a message and no reported episode is known to lack messages, at most 5 s), then closes every bag
(the open episode's as ``incomplete``) and exits 0. A SIGKILL leaves the open episodes' ``.partial``
folders, readable up to their last chunk: ``bag-metrics`` counts an episode whose report is in one (a kill
while its bag waited to be closed) and reports the episode in progress as cut, and ``sg-dqn-nav
bag-repair`` closes them into ordinary bags.
"""
from __future__ import annotations

import bisect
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
from .bags import PARTIAL_SUFFIX, BagWriter
from ..schema import require_positive
from .params import declare_params_or_destroy, params_from
from .spin import run_node

LATE_BAG = "late_messages"
"""The bag that holds what arrived after its episode's bag was closed (warned; never another episode's bag)."""
CLOCKS_KEPT = 4096
"""/clock messages kept to file commands by (~17 min of sim time at 0.25 s; an episode waits at most split_grace)."""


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
class _Episode:
    """One episode's stretch of sim time, stamps in ``(after_ns, end_ns]``, and its bag while it is recorded."""

    after_ns: int
    """Stamp of the previous episode's terminal state (-1 for the first): the episode's messages are stamped later."""
    end_ns: int | None = None
    """Stamp of its terminal state, once a terminal step report or its episode report has said it."""
    steps: list[tuple[int, tuple[str, str, int]]] = field(default_factory=list)
    """(stamp, (scenario, phase, case id)) of its step reports received so far, in order."""
    names: tuple[str, str, int] | None = None
    """(scenario, phase, case id), from its first step report or its episode report."""
    report: EpisodeReport | None = None
    since_ns: int = 0
    """Steady-clock arrival of the episode report."""
    bag: BagWriter | None = None
    end_inferred: bool = False
    """``end_ns`` is the stamp before a later episode's start (its terminal step report never came): the episode
    ended somewhere in ``(its last step, end_ns]``, and whole lost episodes may lie between, until its report says."""

    def holds(self, stamp_ns: int) -> bool:
        return stamp_ns > self.after_ns and (self.end_ns is None or stamp_ns <= self.end_ns)

    @property
    def writable_ns(self) -> int:
        """Messages stamped up to here are written as they come: all of them once the episode has ended, else
        those up to its step report before the latest (the states of the latest step may still be on their
        topics: writing them a batch later keeps a bag's chunks in time order)."""
        if self.end_inferred:
            return self.steps[-1][0] if self.steps else self.after_ns
        if self.end_ns is not None:
            return self.end_ns
        return self.steps[-2][0] if len(self.steps) >= 2 else self.after_ns


@contextmanager
def _signals_deferred():
    """Hold SIGINT/SIGTERM while the bags are being closed (a second Ctrl-C must not corrupt one)."""
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class RecorderNode(Node):
    """Records the episode topics into one MCAP bag per episode, written as the messages arrive (see the module
    docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        self.p = p = declare_params_or_destroy(self, PARAMS)
        self.output_dir = Path(p.output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.bags: list[Path] = []
        """Every bag closed so far, in order."""
        self._pending: list[_Message] = []
        """Messages received and not yet written (the latest step's, or an episode's not yet known)."""
        self._episodes: list[_Episode] = []
        """The episodes whose bags are not closed yet, in time order (the last one is being recorded)."""
        self._closed_end_ns = -1
        """The terminal stamp of the last episode whose bag was closed."""
        self._late_bag: BagWriter | None = None
        """Where messages go that arrive after their episode's bag was closed (opened when the first does)."""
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
        self._last_step: StepReport | None = None
        self._high_water: dict[str, int] = {}
        self._policy = p.policy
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
        left = sorted(p.name for p in self.output_dir.glob(f"*{PARTIAL_SUFFIX}") if p.is_dir())
        if left:
            self.get_logger().warn(f"{len(left)} bag(s) in {self.output_dir} were left open by a recorder that was "
                                   f"killed ({left[0]}...): kept; `sg-dqn-nav bag-repair {self.output_dir}` "
                                   "closes them")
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
                self._closed_end_ns = -1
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
            self._on_step(stamp, raw)
        elif name == T.EPISODE:
            self._on_episode_report(raw)
        elif name == T.PLANNER_INFO and not self.p.policy:
            self._on_planner_info(raw)
        self._finalize()

    def _on_step(self, stamp: int, raw: bytes) -> None:
        """A step report: the episode it belongs to goes on up to ``stamp`` (and ends there if terminal). The step
        reports are one topic, delivered in order: with the episode reports' stretches they say where episodes
        begin and end."""
        self.steps_received += 1
        try:
            step = from_diagnostic_array(deserialize_message(raw, DiagnosticArray), StepReport)
        except ValueError as exc:
            self.get_logger().warn(f"unreadable step report ({exc}); recorded anyway", throttle_duration_sec=5.0)
            return
        self._last_step = step
        names = (step.scenario, step.phase, step.case_id)
        if stamp <= self._closed_end_ns:
            return  # a late one: its episode's bag is closed (the message goes into the late_messages bag)
        last = self._episodes[-1] if self._episodes else None
        holder = next((e for e in self._episodes if e.holds(stamp)), None)
        if holder is not None and holder is not last:  # within an episode known from its report
            holder.steps.append((stamp, names))
            holder.names = holder.names or names
            return
        # Every step report says where its episode began: its stamp less the episode time it reports. A step of a
        # later episode than the open one ends that one just before (its terminal step report never came: a
        # reader queue that overflowed while the recorder was busy drops step reports, and a merged stretch
        # would have its bag written with several episodes' messages before their reports came to split it).
        start_ns = stamp - round(step.time * 1e9)
        if last is not None and last.end_ns is None and last.steps and start_ns > last.steps[-1][0]:
            last.end_ns, last.end_inferred = start_ns - 1, True
        if last is None or (last.end_ns is not None and stamp > last.end_ns):
            after = last.end_ns if last is not None else self._closed_end_ns
            if last is not None and start_ns - 1 > after:  # whole episodes between, none of their steps here
                self._episodes.append(_Episode(after_ns=after, end_ns=start_ns - 1))
                after = start_ns - 1
            last = _Episode(after_ns=after)
            self._episodes.append(last)
        elif not last.holds(stamp):
            return  # before every open episode and after the last closed one: nothing to learn from it
        last.steps.append((stamp, names))
        last.names = last.names or names
        if step.outcome != "running":
            last.end_ns = stamp

    def _on_episode_report(self, raw: bytes) -> None:
        """An episode report: its episode is the stretch ``(start_ns - 1, end_ns]``, carved out of the episode
        that holds it (the open one, when the report comes before its terminal step report; the first one, for
        the reports of earlier episodes that a recorder joining late gets from the transient-local history), or
        a new one (what was before it and is not known becomes an episode without a report)."""
        try:
            report = from_diagnostic_array(deserialize_message(raw, DiagnosticArray), EpisodeReport)
        except ValueError as exc:
            self.get_logger().warn(f"unreadable episode report ({exc}); recorded anyway", throttle_duration_sec=5.0)
            return
        if report.end_ns <= self._closed_end_ns:
            self.get_logger().warn(f"episode report of case {report.case_id} came after its bag was closed",
                                   throttle_duration_sec=5.0)
            return
        episode = next((e for e in self._episodes if e.end_ns == report.end_ns), None)
        if episode is None:
            holder = next((e for e in self._episodes if e.holds(report.end_ns)), None)
            if holder is None:  # after every episode known
                after = self._episodes[-1].end_ns if self._episodes else self._closed_end_ns
                if report.start_ns - 1 > after:
                    self._episodes.append(_Episode(after_ns=after, end_ns=report.start_ns - 1))
                    after = report.start_ns - 1
                episode = _Episode(after_ns=after, end_ns=report.end_ns)
                self._episodes.append(episode)
            else:
                episode = holder
                if report.start_ns - 1 > episode.after_ns:
                    episode = self._split(episode, report.start_ns - 1)
                if episode.end_ns is None or episode.end_ns > report.end_ns:
                    self._split(episode, report.end_ns)
        episode.report = report
        episode.names = episode.names if episode.bag is not None else (report.scenario, report.phase, report.case_id)
        episode.since_ns = self._wall.now().nanoseconds

    def _split(self, episode: _Episode, at_ns: int) -> _Episode:
        """Cut ``episode`` at ``at_ns``: it keeps ``(after_ns, at_ns]``; the returned episode, inserted after it,
        takes the rest. An open bag goes with the episode's first step (whose case named it): messages already
        written into it stay there."""
        later = _Episode(after_ns=at_ns, end_ns=episode.end_ns, steps=[s for s in episode.steps if s[0] > at_ns])
        episode.steps = [s for s in episode.steps if s[0] <= at_ns]
        episode.end_ns, episode.end_inferred = at_ns, False  # (an inferred end is an exact bound of what follows)
        if episode.bag is not None and not episode.steps and later.steps:
            later.bag, later.names, episode.bag = episode.bag, episode.names, None
        if episode.bag is None:
            episode.names = episode.steps[0][1] if episode.steps else None
        if later.bag is None:
            later.names = later.steps[0][1] if later.steps else None
        self._episodes.insert(self._episodes.index(episode) + 1, later)
        return later

    def _on_planner_info(self, raw: bytes) -> None:
        known = self._policy
        try:
            self._policy = diagnostic_values(deserialize_message(raw, DiagnosticArray), "planner").get(
                "policy", self._policy)
        except ValueError as exc:
            self.get_logger().warn(f"unreadable planner info ({exc}); recorded anyway", throttle_duration_sec=5.0)
        if self._policy and self._policy != known:
            # the bags opened before the info came (a restarted recorder's history, waiting for split_grace)
            for episode in self._episodes:
                if episode.bag is not None:
                    episode.bag.note_metadata({"policy": self._policy})

    def _file_unstamped(self, force: bool = False) -> None:
        """Give each waiting message without a header the stamp of the last /clock published before it, once a
        /clock published after it has arrived (every clock before it has then arrived too: one topic is
        delivered in order), or at once if ``force`` (a bag is being closed: what has not arrived by then is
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

    def _commands_in(self, episode: _Episode) -> bool:
        """Every topic without a header (``/cmd_vel``) that is still published has delivered a message published
        after the first /clock past the episode's end, so all its messages of the episode are in (one topic is
        delivered in order). The next episode's first state does not say so: a recorder that fell behind takes
        the backlogs of the topics in any order, and filed the last commands of an episode into the next bag."""
        if T.CLOCK not in self._names or self._unstamped_after(None):
            return True  # filed by arrival (no /clock recorded), or nobody publishes them
        boundary = self._clock_after(episode.end_ns)
        return boundary is not None and self._unstamped_after(boundary)

    def _commands_owed(self, episode: _Episode) -> bool:
        """The next episode's first /clock has arrived and some topic without a header, still published, has
        not yet delivered a message published after it."""
        boundary = self._clock_after(episode.end_ns)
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

    def _reported(self) -> list[_Episode]:
        return [e for e in self._episodes if e.report is not None]

    @property
    def known_gaps(self) -> bool:
        """Some reported episode is known to lack messages that are on their way: step reports or states short
        of its report, or commands published before the next episode's first /clock. The drain at SIGINT goes on
        while this holds (Fast DDS resends what a stalled reader missed on its writers' ~3 s heartbeats)."""
        return any(not self._has_all(e) or self._commands_owed(e) for e in self._reported())

    def _on_timer(self) -> None:
        self._finalize()

    @property
    def messages_received(self) -> int:
        """Messages taken from the middleware so far (resends included)."""
        return self._received

    @property
    def episodes_received(self) -> int:
        """Finished episodes whose messages have all arrived (closed or about to be)."""
        return self._episodes_written + sum(1 for e in self._reported() if self._has_all(e))

    # ------------------------------------------------------------- writing
    def _complete(self, episode: _Episode) -> bool:
        """The episode's messages are in and the next episode has begun (so the command answering
        the terminal state, stamped ``<= end_ns``, has arrived: a lockstep simulator waits for it
        before publishing the next state)."""
        begun = any(self._high_water.get(name, -1) > episode.end_ns for name in (T.CLOCK, T.ODOM))
        return begun and self._has_all(episode) and self._commands_in(episode) and self._policy_known()

    def _policy_known(self) -> bool:
        """The bag's ``policy`` metadata is known: the parameter, a ``/planner/info`` received, or no planner
        publishing one. A lockstep simulator starts once /odom has its subscribers, which says nothing about
        the recorder having matched the planner's latched info: under load a fast first episode ended before
        it arrived and its bag said "unknown". Waiting is bounded by ``split_grace``."""
        if self._policy or T.PLANNER_INFO not in self._names:
            return True
        return self.count_publishers(self._names[T.PLANNER_INFO]) == 0

    def _has_all(self, episode: _Episode) -> bool:
        """Every step report and state of the reported episode arrived (delivery on one topic is in order,
        so a topic seen up to ``end_ns`` has delivered everything stamped before). Markers are not
        awaited: they are a display topic throttled by the publisher's wall-clock period, so a fast
        episode's last marker may be its first state's, and waiting for one at ``end_ns`` held the
        last bag of every recording for ``split_grace`` and flagged it as missing messages."""
        for name in (T.CLOCK, T.ODOM, T.HUMANS):
            if name in self._high_water and self._high_water[name] < episode.end_ns:
                return False
        return T.STEP not in self._names or len(episode.steps) >= episode.report.steps

    def _write_settled(self, episode: _Episode | None = None, everything: bool = False) -> None:
        """Write each pending message whose episode is known into that episode's bag (opened here), one flushed
        chunk per bag; with ``episode``, only its messages (``everything``: all that are pending). A message
        stamped within an episode whose bag is already closed goes into the ``late_messages`` bag, never into
        another episode's."""
        if not self._pending:
            return
        written: set[int] = set()
        try:
            late = [m for m in self._pending if m.stamp_ns <= self._closed_end_ns]
            if late:
                self.get_logger().warn(f"{len(late)} message(s) came after their episode's bag was closed: "
                                       "written into the late_messages bag", throttle_duration_sec=5.0)
                if self._late_bag is None:
                    self._late_bag = BagWriter(self.output_dir, LATE_BAG, self.p.fast_bag_yaml)
                self._write_batch(self._late_bag, sorted(late), written)
            for e in [episode] if episode is not None else self._episodes:
                bound = e.writable_ns
                batch = sorted(m for m in self._pending if m.seq not in written and m.stamp_ns > e.after_ns
                               and (everything or m.stamp_ns <= bound))
                if not batch or (e.bag is None and e.names is None and not everything):
                    continue  # an episode not named yet (no step report in it so far)
                if e.bag is None:
                    e.bag = self._open_bag(e.names or self._names_from_last_step())
                self._write_batch(e.bag, batch, written)
        finally:
            if written:
                self._pending = [m for m in self._pending if m.seq not in written]

    @staticmethod
    def _write_batch(bag: BagWriter, batch: list[_Message], written: set[int]) -> None:
        for m in batch:
            bag.add(m.topic, m.type_name, m.qos, m.stamp_ns, m.raw)
            written.add(m.seq)  # (a KeyboardInterrupt in add leaves the rest pending, none twice)
        bag.flush()

    def _open_bag(self, names: tuple[str, str, int]) -> BagWriter:
        scenario, phase, case_id = names
        stem = f"{scenario}_{phase}_case{case_id:04d}" if case_id >= 0 else "unknown_episode"
        # (the policy: the planner's latched info is in the first bag only; a bag left open by a kill needs it)
        known = {"policy": self._policy} if self._policy else None
        return BagWriter(self.output_dir, stem, self.p.fast_bag_yaml, known_metadata=known)

    def _names_from_last_step(self) -> tuple[str, str, int]:
        step = self._last_step
        return (step.scenario, step.phase, step.case_id) if step else ("unknown", "", -1)

    def _close(self, episode: _Episode, extra: dict[str, str], everything: bool = False) -> None:
        """Write the episode's remaining messages (``everything``: all pending) and close its bag. The episode
        leaves the queue only once its bag is in place: a close interrupted by Ctrl-C (KeyboardInterrupt)
        leaves it queued, and :meth:`close` finishes it. An episode with nothing in it leaves no bag; one without
        a step report or an episode report is named ``unknown_episode`` (the last one: after the last step)."""
        if episode.bag is None and not any(everything or episode.holds(m.stamp_ns) for m in self._pending):
            self._episodes.remove(episode)  # a stretch the recorder received nothing of
            self._closed_end_ns = max(self._closed_end_ns, episode.end_ns if episode.end_ns is not None else -1)
            return
        if episode.names is None:
            last = episode is self._episodes[-1]
            episode.names = self._names_from_last_step() if last else ("unknown", "", -1)
        if episode.bag is None:
            episode.bag = self._open_bag(episode.names)
        self._write_settled(episode, everything)
        scenario, phase, case_id = episode.names
        path = episode.bag.close({"scenario": scenario, "phase": phase, "case_id": str(case_id),
                                  "policy": self._policy or "unknown", "recorder": f"sg_dqn_nav {__version__}",
                                  **extra})
        self._episodes.remove(episode)
        if episode.end_ns is not None:
            self._closed_end_ns = max(self._closed_end_ns, episode.end_ns)
        self.bags.append(path)
        self._say(f"wrote {path} ({episode.bag.messages} messages, {extra.get('outcome')})")

    def _finalize(self, force: bool = False) -> None:
        """Write what is settled; close the bags of the reported episodes that are complete (all of them if
        ``force``), in order."""
        self._write_settled()
        while self._episodes:
            episode = self._episodes[0]
            if episode.report is None:
                # Reports arrive in order: once a later episode's has come and its bag is due, this one's is not
                # coming (it began before what this recorder received, or its terminal step report was lost).
                later = next((e for e in self._episodes if e.report is not None), None)
                if episode.end_ns is None or later is None or not self._due(later, force):
                    return
                self._say(f"case {episode.names[2] if episode.names else '?'}: no episode report for it; closing "
                          "its bag as incomplete", warn=episode.names is not None)
                self._close(episode, {"outcome": "incomplete"})
                continue
            if not self._due(episode, force):
                return
            late = not self._complete(episode)
            if force or late:
                self._file_unstamped(force=True)
            if not self._has_all(episode):
                self._say(f"case {episode.report.case_id}: some of its step reports or states never arrived; "
                          "closing the bag without them", warn=True)
            r = episode.report
            self._close(episode, {"episode": str(r.episode), "outcome": r.outcome, "time": repr(r.time),
                                  "steps": str(r.steps)})
            self._episodes_written += 1

    def _due(self, episode: _Episode, force: bool) -> bool:
        """The reported episode's bag is to be closed now: complete, or its report came ``split_grace`` ago."""
        return force or self._complete(episode) or (
            self._wall.now().nanoseconds - episode.since_ns > self.p.split_grace * 1e9)

    def close(self) -> list[Path]:
        """Close every bag: reported episodes, then the open ones as ``incomplete``."""
        with _signals_deferred():
            self._write_all()
        return self.bags

    def _write_all(self) -> None:
        self._file_unstamped(force=True)
        self._finalize(force=True)
        if self._pending and not self._episodes:  # messages before any step report
            self._episodes.append(_Episode(after_ns=self._closed_end_ns))
        while self._episodes:
            if self._episodes[0].report is not None:  # reported after one that was not: closed as reported
                self._finalize(force=True)
                continue
            self._close(self._episodes[0], {"outcome": "incomplete"}, everything=len(self._episodes) == 1)
        if self._late_bag is not None:
            self._write_settled()  # (late ones filed by the last closes)
            self.bags.append(self._late_bag.close({"outcome": "late", "policy": self._policy or "unknown",
                                                   "recorder": f"sg_dqn_nav {__version__}"}))
            self._say(f"wrote {self.bags[-1]} ({self._late_bag.messages} messages that came after their "
                      "episodes' bags were closed)", warn=True)
            self._late_bag = None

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
