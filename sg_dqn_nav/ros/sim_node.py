"""``crowd_sim``: the crowd simulator (:class:`crowd_sim_node.env.CrowdSim`) as a ROS 2 node.

Publishes (resolved names in the root namespace; QoS profiles from :mod:`msg_adapters.topics`):

- ``/clock`` rosgraph_msgs/Clock, CLOCK_QOS: sim time, +0.25 s per step (and +0.25 s between
  episodes, so that every episode owns a disjoint range of stamps).
- ``/odom`` nav_msgs/Odometry, STATE_QOS: robot pose in ``odom`` (= ``map``), twist in ``base_link``.
- ``/humans`` sensor_msgs/PointCloud2, STATE_QOS: the crowd, same stamp as ``/odom``.
- ``/goal_pose`` geometry_msgs/PoseStamped, LATCHED_QOS (transient local, depth 1).
- ``/crowd_sim/markers`` visualization_msgs/MarkerArray, MARKER_QOS (if ``publish_markers``; at most one per
  ``marker_period`` wall seconds besides those of each episode's first and last state, none while nobody
  subscribes).
- ``/crowd_sim/step`` diagnostic_msgs/DiagnosticArray, REPORT_QOS: a :class:`~msg_adapters.StepReport`
  per step (reward, min separation, discomfort, outcome): what the bag metrics are computed from.
- ``/crowd_sim/episode`` diagnostic_msgs/DiagnosticArray, REPORT_QOS: an
  :class:`~msg_adapters.EpisodeReport` per finished episode (case id, outcome, time, ...).

Subscribes ``/cmd_vel`` geometry_msgs/Twist (body frame), SIM_CMD_QOS (volatile).

Stepping:

- ``lockstep: true``: after publishing a state the node waits for the first ``/cmd_vel`` that arrives
  after that publish and steps at once with it (Twist has no stamp, so commands are counted: every
  published state, terminal ones included, consumes exactly one command). A state still unanswered
  after 0.1 s is published again with the same stamp (a subscriber matched just before the first
  publish can miss it; planners answer once per stamp). If no command arrives within
  ``cmd_timeout`` wall seconds it logs a warning and steps with zero velocity. Before the first
  state it waits for ``wait_for_subscribers`` subscribers on ``/odom`` and ``/humans`` and, in
  lockstep, for its ``/cmd_vel`` subscription to match a publisher.
- ``lockstep: false``: one step every 0.25 / ``real_time_factor`` wall seconds with the latest
  command; zero velocity if that command is older than ``cmd_timeout`` sim seconds.

The goal of the next episode is published (stamped with that episode's first stamp) as soon as an
episode ends, before the next state, so that a planner never pairs a new state with an old goal.
The node keeps ``use_sim_time`` false: it is the clock. After ``episodes`` episodes it logs the
metrics table, waits (up to ``exit_flush_timeout`` wall seconds; Fast DDS answers on its ~3 s heartbeat)
until every reliable subscriber has acknowledged what it published, so that a lagging recorder loses
nothing, and :func:`main` returns 0.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.task import Future

from msg_adapters import (EpisodeReport, StepReport, crowd_markers, goal_to_pose_stamped,
                          twist_to_velocity)
from msg_adapters.cdr import clock_cdr, odometry_cdr, pointcloud_cdr, report_cdr
from msg_adapters.detections import detections_to_pose_array, world_to_sensor
from msg_adapters import topics as T
from crowd_sim_node.config import PHASES, SCENARIOS, sim_config_with
from crowd_sim_node.env import CrowdSim, Observation, Outcome
from crowd_sim_node.metrics import EpisodeRecord, MetricsAccumulator, format_table
from crowd_sim_node.detections import DetectorConfig, detect
from crowd_sim_node.social import episode_social_metrics

from ..schema import require_non_negative, require_one_of, require_positive
from .params import declare_params_or_destroy, params_from
from .spin import run_node

CONFIG_HEADER = """\
crowd_sim node (sg_dqn_nav/ros/sim_node.py): the declared defaults, generated from CrowdSimSettings
(python -m sg_dqn_nav.ros.config_files --write config). Use with
  crowd_sim --ros-args --params-file config/crowd_sim.yaml -p episodes:=20
(-p after the file overrides it). Times: s; the node itself never uses sim time (it is the clock).
"""


@dataclass(frozen=True)
class CrowdSimSettings:
    """The crowd_sim node's parameters (the one schema: ROS parameters and config/crowd_sim.yaml come from here;
    the simulator's own settings are ``sim``, parsed by the one parser of ``crowd_sim_node.config``)."""

    scenario: str = "simple"
    """'simple' (5 circle-crossing humans) or 'complex' (+5 square-crossing)"""
    phase: str = "test"
    """case family: 'train', 'val' or 'test' (held-out cases)"""
    first_case: int = 0
    """case id of the first episode; episode i runs case first_case + i"""
    episodes: int = 1
    """number of episodes to run before the node exits (code 0)"""
    lockstep: bool = False
    """step as soon as the command answering the current state arrives (else step on a wall timer, see
    real_time_factor)"""
    real_time_factor: float = 1.0
    """sim seconds per wall second when lockstep is false"""
    cmd_timeout: float = 1.0
    """lockstep: wall seconds to wait for a command before stepping with zero velocity; otherwise: sim seconds
    after which a command is stale (robot stops)"""
    wait_for_subscribers: int = 1
    """before the first step, wait until /odom and /humans (or, with publish_detections, people_detections) each
    have this many matched subscribers (and, in lockstep, /cmd_vel a publisher); 0 = at once"""
    startup_timeout: float = 0.0
    """wall seconds to wait for those subscribers before giving up (exit code 1); 0 waits forever"""
    publish_markers: bool = True
    """publish the RViz MarkerArray on crowd_sim/markers"""
    marker_period: float = 0.1
    """wall seconds between two MarkerArrays at least (display only: a fast lockstep run need not build one per
    state, RViz cannot show them), and one for the first and the last state of every episode; 0 = one per state.
    Nothing is built while crowd_sim/markers has no subscriber"""
    frame_id: str = "map"
    """world frame of the humans, the goal and the markers"""
    odom_frame_id: str = "odom"
    """frame of the odometry pose (identical to the world frame here)"""
    base_frame_id: str = "base_link"
    """the robot's body frame (odometry child frame, cmd_vel frame)"""
    exit_flush_timeout: float = 10.0
    """wall seconds the node waits, after its last episode, until every reliable subscriber has acknowledged
    what it published, before it exits: a reader that lags (a recorder on a loaded machine) still gets the
    last states and reports, which nobody can resend once the node is gone; 0 = exit at once"""
    enable_stamped_cmd_vel: bool = False
    """read /cmd_vel as geometry_msgs/TwistStamped (a planner with enable_stamped_cmd_vel)"""
    publish_detections: bool = False
    """also publish what a people detector would see on people_detections (geometry_msgs/PoseArray in
    sensor_frame_id): positions with detection_noise, detection_miss_rate and detection_false_rate"""
    detection_noise: float = 0.05
    """detections' Gaussian position noise per axis, m"""
    detection_miss_rate: float = 0.1
    """probability that a person is not detected in a frame"""
    detection_false_rate: float = 0.0
    """expected false detections per frame (within 5 m of the robot)"""
    detection_seed: int = 0
    """seeds the detections' noise (each episode: its own stream from this seed and its case id)"""
    sensor_frame_id: str = "base_laser"
    """frame of the detections: the sensor, mounted at (sensor_x, sensor_y, sensor_yaw) in the body frame"""
    sensor_x: float = 0.0
    """m"""
    sensor_y: float = 0.0
    """m"""
    sensor_yaw: float = 0.0
    """rad"""
    sim: str = ""
    """simulator settings 'KEY=VALUE;KEY=VALUE' (crowd_sim_node.config.SimConfig fields, reward.X, orca.X), as
    `sg-dqn-nav evaluate --sim`, e.g. 'timeout_rule=time_limit;reward.goal_radius=0.2'; '' = the scenario's
    defaults"""

    def __post_init__(self) -> None:
        require_one_of("scenario", self.scenario, SCENARIOS)
        require_one_of("phase", self.phase, PHASES)
        for name in ("first_case", "wait_for_subscribers", "startup_timeout", "marker_period", "exit_flush_timeout"):
            require_non_negative(name, getattr(self, name))
        for name in ("episodes", "real_time_factor", "cmd_timeout"):
            require_positive(name, getattr(self, name))
        detector_of(self)  # the detection settings are checked where they live
        sim_config_with("simple", _sim_settings(self.sim), "sim")  # a ValueError that names the bad setting



def detector_of(p) -> DetectorConfig:
    """The simulated detector of the node's parameters (the settings or their values)."""
    return DetectorConfig(noise_std=p.detection_noise, miss_rate=p.detection_miss_rate,
                          false_positive_rate=p.detection_false_rate)


PARAMS = params_from(CrowdSimSettings)


def _sim_settings(value: str) -> list[str]:
    return [item for item in value.split(";") if item.strip()]


RECENT_RECORDS = 100
"""Episode records the node keeps in ``records`` (for tests and callers in process); older ones are dropped."""
LOCKSTEP_POLL_S = 0.01
"""Wall period of the lockstep watchdog (cmd_timeout checks and the wait for subscribers)."""
STATE_RESEND_S = 0.1
"""Lockstep: a state still unanswered after this many wall seconds is published again (same stamp)."""


class CrowdSimNode(Node):
    """Runs ``episodes`` episodes of :class:`CrowdSim` over ROS topics (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("crowd_sim", **kwargs)
        self.p = p = declare_params_or_destroy(self, PARAMS)
        self.cfg = sim_config_with(p.scenario, _sim_settings(p.sim), "sim")
        self.sim = CrowdSim(self.cfg)
        self._turn_period = self.cfg.time_step if self.cfg.robot_kinematics == "unicycle" else None
        """A unicycle robot reads /cmd_vel as linear.x and angular.z over one step (msg_adapters.robot)."""
        self.dt_ns = int(round(self.cfg.time_step * 1e9))
        self.done = Future()
        """Completes with the exit code (0 after the last episode, 1 if the subscribers never came)."""
        self.records: list[EpisodeRecord] = []
        """The latest finished episodes' records, as ``sg-dqn-nav evaluate`` builds them (no decision times): at
        most 2 x ``RECENT_RECORDS``; every episode is in ``_metrics``, which the final table comes from."""
        self._metrics = MetricsAccumulator(self.cfg.time_limit, self.cfg.time_step, v_pref=self.cfg.robot_v_pref)

        self._pub = {name: self.create_publisher(T.TOPICS[name].msg_type, name, T.TOPICS[name].qos)
                     for name in (T.CLOCK, T.ODOM, T.HUMANS, T.GOAL, T.STEP, T.EPISODE)}
        if p.publish_markers:
            self._pub[T.MARKERS] = self.create_publisher(T.TOPICS[T.MARKERS].msg_type, T.MARKERS, T.MARKER_QOS)
        if p.publish_detections:
            self._pub[T.PEOPLE] = self.create_publisher(T.TOPICS[T.PEOPLE].msg_type, T.PEOPLE, T.STATE_QOS)
            self._detector = detector_of(p)
        self._cmd_sub = self.create_subscription(T.cmd_vel_spec(p.enable_stamped_cmd_vel).msg_type, T.CMD_VEL,
                                                 self._on_cmd, T.SIM_CMD_QOS)

        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._started_ns = self._wall.now().nanoseconds
        self._running = False
        self._global_step = 0          # sim time = global_step * dt
        self._episode = 0              # index of the current episode
        self._obs: Observation | None = None
        self._terminal = False         # the published state ends its episode
        self._awaiting = False         # lockstep: a state is out, its command has not come
        self._awaiting_since = 0
        self._sent_ns = 0              # steady time of the last (re)publication of the state
        self._state_cache: list = []   # the state's clock, odometry and crowd messages, for a resend
        self._markers_sent_ns = -(1 << 62)  # steady time of the last MarkerArray
        self._latest_velocity = np.zeros(2)
        self._latest_cmd_ns: int | None = None
        self._episode_start_ns = 0
        self._rewards: list[float] = []
        self._min_seps: list[float] = []
        self._discomfort = 0
        period = LOCKSTEP_POLL_S if p.lockstep else self.cfg.time_step / p.real_time_factor
        self._timer = self.create_timer(period, self._on_timer, clock=self._wall)
        self.get_logger().info(
            f"{p.episodes} episode(s) of {p.scenario}/{p.phase} from case {p.first_case}, "
            + ("lockstep" if p.lockstep else f"real-time factor {p.real_time_factor}")
            + f"; waiting for {p.wait_for_subscribers} subscriber(s) on {self._pub[T.ODOM].topic_name}")

    # ----------------------------------------------------------------- time
    @property
    def now_ns(self) -> int:
        return self._global_step * self.dt_ns

    @property
    def case_id(self) -> int:
        return self.p.first_case + self._episode

    # ------------------------------------------------------------ callbacks
    def _on_cmd(self, msg) -> None:
        if self._obs is None or self.done.done():
            return
        try:
            twist = msg.twist if self.p.enable_stamped_cmd_vel else msg
            velocity = twist_to_velocity(twist, float(self._obs.robot[8]), self._turn_period)
        except ValueError as exc:
            self.get_logger().warn(f"ignoring /cmd_vel: {exc}; using zero velocity", throttle_duration_sec=1.0)
            velocity = np.zeros(2)
        self._latest_velocity, self._latest_cmd_ns = velocity, self.now_ns
        if self.p.lockstep and self._awaiting:
            self._answer(velocity)

    def _on_timer(self) -> None:
        if self.done.done():
            return
        if not self._running:
            self._check_startup()
        elif self.p.lockstep:
            now = self._wall.now().nanoseconds
            if self._awaiting and now - self._awaiting_since > self.p.cmd_timeout * 1e9:
                if not self._terminal:
                    self.get_logger().warn(f"no /cmd_vel within {self.p.cmd_timeout} s (wall) of state "
                                           f"{self.now_ns / 1e9:.2f} s: stepping with zero velocity")
                self._answer(np.zeros(2))
            elif self._awaiting and now - self._sent_ns > STATE_RESEND_S * 1e9:
                self._resend_state()
        elif self._terminal:
            self._next_episode()
        else:
            fresh = self._latest_cmd_ns is not None and self.now_ns - self._latest_cmd_ns <= self.p.cmd_timeout * 1e9
            if not fresh and self._latest_cmd_ns is not None:
                self.get_logger().warn(f"/cmd_vel older than {self.p.cmd_timeout} s (sim): robot stops",
                                       throttle_duration_sec=5.0)
            self._step(self._latest_velocity if fresh else np.zeros(2))

    def _check_startup(self) -> None:
        need = self.p.wait_for_subscribers
        crowd = self._pub[T.HUMANS].get_subscription_count()
        if T.PEOPLE in self._pub:  # a planner may read the crowd from the detections instead
            crowd = max(crowd, self._pub[T.PEOPLE].get_subscription_count())
        have = min(self._pub[T.ODOM].get_subscription_count(), crowd)
        # Lockstep also needs this node's cmd_vel reader matched to a writer, or the first answer is lost.
        commander = not (self.p.lockstep and need) or self._cmd_sub.get_publisher_count() > 0
        if have >= need and commander:
            self._running = True
            self._begin_episode(publish_goal=True)
            return
        waited = (self._wall.now().nanoseconds - self._started_ns) / 1e9
        if self.p.startup_timeout and waited > self.p.startup_timeout:
            self.get_logger().error(f"gave up after {waited:.1f} s: {have} of {need} subscriber(s) on "
                                    f"{self._pub[T.ODOM].topic_name} and {self._pub[T.HUMANS].topic_name}")
            self.done.set_result(1)
        else:
            self.get_logger().info(f"waiting for subscribers ({have} of {need})", throttle_duration_sec=5.0)

    # ------------------------------------------------------------- episodes
    def _answer(self, velocity: np.ndarray) -> None:
        """The command for the published state (lockstep)."""
        self._awaiting = False
        if self._terminal:
            self._next_episode()
        else:
            self._step(velocity)

    def _begin_episode(self, publish_goal: bool) -> None:
        self._obs = self.sim.reset(self.p.phase, self.case_id)
        self._detection_rng = np.random.default_rng([self.p.detection_seed, self.case_id])
        self._episode_start_ns = self.now_ns
        self._rewards, self._min_seps, self._discomfort = [], [], 0
        self._states = [self._obs]  # the episode's states, for its social metrics (cleared every episode)
        self._terminal = False
        self._latest_velocity, self._latest_cmd_ns = np.zeros(2), None
        self._markers_sent_ns = -(1 << 62)  # every episode's first state has its markers (and so every bag)
        if publish_goal:
            self._publish_goal(self.now_ns)
        self._publish_state()

    def _next_episode(self) -> None:
        if self._episode + 1 >= self.p.episodes:
            self._finish()
            return
        self._episode += 1
        self._global_step += 1
        self._begin_episode(publish_goal=False)  # published when the previous episode ended

    def _step(self, velocity: np.ndarray) -> None:
        res = self.sim.step(velocity)
        self._global_step += 1
        self._obs = res.observation
        self._states.append(res.observation)
        self._rewards.append(res.reward)
        self._min_seps.append(res.min_separation)
        self._discomfort += int(res.discomfort)
        outcome = res.outcome.name.lower()
        report = StepReport(scenario=self.p.scenario, phase=self.p.phase, case_id=self.case_id,
                            step=len(self._rewards), time=res.time, reward=res.reward,
                            min_separation=res.min_separation, discomfort=res.discomfort, outcome=outcome)
        self._pub[T.STEP].publish(report_cdr(report, self.now_ns))
        self._publish_state(terminal=res.done)
        if res.done:
            self._end_episode(res.outcome, res.time)

    def _end_episode(self, outcome: Outcome, time: float) -> None:
        name = outcome.name.lower()
        social = episode_social_metrics(np.stack([s.robot for s in self._states]),
                                        np.stack([s.humans for s in self._states]), self.cfg.time_step)
        record = EpisodeRecord(case_id=self.case_id, outcome=name, time=time, rewards=list(self._rewards),
                               discomfort_steps=self._discomfort, min_separations=list(self._min_seps),
                               social=social)
        self.records.append(record)
        self._metrics.add(record)
        if len(self.records) > 2 * RECENT_RECORDS:  # (the final table comes from the running sums)
            del self.records[:-RECENT_RECORDS]
        report = EpisodeReport(scenario=self.p.scenario, phase=self.p.phase, case_id=self.case_id,
                               episode=self._episode, outcome=name, time=time, steps=len(self._rewards),
                               discomfort_steps=self._discomfort, total_reward=float(sum(self._rewards)),
                               start_ns=self._episode_start_ns, end_ns=self.now_ns,
                               time_limit=self.cfg.time_limit, time_step=self.cfg.time_step,
                               v_pref=self.cfg.robot_v_pref)
        self._pub[T.EPISODE].publish(report_cdr(report, self.now_ns))
        self.get_logger().info(f"episode {self._episode + 1}/{self.p.episodes} (case {self.case_id}): "
                               f"{name} at {time:.2f} s")
        self._terminal = True
        if self._episode + 1 < self.p.episodes:
            self._publish_goal(self.now_ns + self.dt_ns)  # the next episode's goal, before its first state

    def _finish(self) -> None:
        self._awaiting = False
        table = format_table([("crowd_sim", self._metrics.metrics())])
        self.get_logger().info(f"finished {self._metrics.cases} episode(s):\n{table}")
        self.done.set_result(0)

    # ----------------------------------------------------------- publishing
    def _publish_goal(self, stamp_ns: int) -> None:
        self._pub[T.GOAL].publish(goal_to_pose_stamped(self.cfg.robot_goal, stamp_ns, self.p.frame_id))

    def _publish_state(self, terminal: bool = False) -> None:
        """Clock, odometry, crowd and markers of the current state, all stamped with the sim time. A
        ``terminal`` state (the episode's last) always gets its markers, like the first, so that every
        bag shows where its episode ended."""
        obs, t = self._obs, self.now_ns
        # Written as CDR here (msg_adapters.cdr): what rclpy would build and serialize, in an eighth of the time
        self._state_cache = [clock_cdr(t), odometry_cdr(obs.robot, t, self.p.odom_frame_id, self.p.base_frame_id),
                             pointcloud_cdr(obs.humans, t, self.p.frame_id)]
        if T.PEOPLE in self._pub:  # in the sensor frame, as a detector mounted on the robot reports them
            seen = detect(obs.humans, obs.robot[0:2], self._detector, self._detection_rng)
            mount = (self.p.sensor_x, self.p.sensor_y, self.p.sensor_yaw)
            points = world_to_sensor(seen, obs.robot[0:2], float(obs.robot[8]), mount)
            self._state_cache.append(detections_to_pose_array(points, t, self.p.sensor_frame_id))
        for name, msg in zip((T.CLOCK, T.ODOM, T.HUMANS, T.PEOPLE), self._state_cache):
            self._pub[name].publish(msg)
        now = self._wall.now().nanoseconds
        if (T.MARKERS in self._pub and (terminal or now - self._markers_sent_ns >= self.p.marker_period * 1e9)
                and self._pub[T.MARKERS].get_subscription_count() > 0):
            self._pub[T.MARKERS].publish(crowd_markers(obs.robot, obs.humans, t, self.p.frame_id,
                                                       goal_radius=self.cfg.reward.goal_radius))
            self._markers_sent_ns = now
        self._awaiting = True
        self._awaiting_since = self._sent_ns = now

    def _resend_state(self) -> None:
        """Publish the awaited state again: a subscriber that matched just before the first publish
        may have missed it. Planners answer one command per stamp, so a repeat is harmless."""
        for name, msg in zip((T.CLOCK, T.ODOM, T.HUMANS, T.PEOPLE), self._state_cache):
            self._pub[name].publish(msg)
        self._sent_ns = self._wall.now().nanoseconds

    def flush(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (wall, in total) until every reliable subscriber acknowledged what
        was published; returns whether all did. Publishing only hands the data to the transport: a
        reader that lags behind (a recorder under load) and lost a sample needs the writer alive to
        resend it, so the node must not exit before the acknowledgements (a demo under CI load lost
        the last 7 states and the report of its last episode when this wait was 0.5 s)."""
        start = self._wall.now().nanoseconds
        deadline = start + int(timeout_s * 1e9)
        ok = True
        for pub in self._pub.values():
            left = max(0, deadline - self._wall.now().nanoseconds)
            try:
                ok = pub.wait_for_all_acked(Duration(nanoseconds=left)) and ok
            except _rclpy.RCLError:
                if self.context.ok():
                    raise
                return False  # Ctrl-C/SIGTERM while flushing: the context is gone, nothing more to wait for
        waited = (self._wall.now().nanoseconds - start) / 1e9
        if ok:
            self.get_logger().info(f"every subscriber acknowledged in {waited:.2f} s")
        else:
            self.get_logger().warn(f"not every subscriber acknowledged within {timeout_s} s; exiting anyway")
        return ok


def main(args: list[str] | None = None) -> int:
    def finished(node: CrowdSimNode) -> int:
        code = node.done.result() if node.done.done() else 0
        if node.p.exit_flush_timeout > 0:
            node.flush(node.p.exit_flush_timeout)
        return code

    return run_node("crowd_sim", CrowdSimNode, args, until=lambda node: node.done, on_done=finished)


if __name__ == "__main__":
    sys.exit(main())
