"""``planner``: a :class:`~sg_dqn_nav.common.policy.Policy` (any registered method) as a ROS 2 node.

Subscribes (QoS profiles from :mod:`msg_adapters.topics`):

- ``/odom`` nav_msgs/Odometry, PLANNER_STATE_QOS: robot pose (world frame ``odom``/``map``), twist in ``base_link``.
- ``/humans`` sensor_msgs/PointCloud2, PLANNER_STATE_QOS: the crowd (fields x, y, vx, vy, radius, id).
- ``/goal_pose`` geometry_msgs/PoseStamped, LATCHED_QOS: the goal; a new goal resets the policy.

Publishes:

- ``/cmd_vel`` geometry_msgs/Twist, CMD_QOS: velocity in the robot's body frame.
- ``/planner/info`` diagnostic_msgs/DiagnosticArray, LATCHED_QOS: policy name, model, status.
- ``/planner/markers`` visualization_msgs/MarkerArray, MARKER_QOS: the policy's attention weights,
  only while someone subscribes and only for policies with an ``attention(robot, humans)`` method.

When it decides (one decision per state, i.e. per 0.25 s step):

- **On state**: as soon as an ``/odom`` and a ``/humans`` message with the *same stamp*, newer than
  the last answered one, have both arrived, it publishes one command. This answers a lockstep
  simulator promptly and exactly once per state.
- **On the control timer** (``lockstep: false`` only): every 0.25 s of ROS time (sim time with
  ``use_sim_time``) it answers the latest state if it has not been answered (e.g. stamps that never
  pair), or else repeats the last command.
- **Stale states**: an ``/odom`` or ``/humans`` message whose stamp is not newer than that topic's message
  in the last answered state, or repeats the previous one (a clock that went back, a replayed message), is
  not obeyed: a zero Twist (lockstep: nothing) and one throttled warning naming the cause; it does not count as fresh.
  In lockstep, the latest state arriving again is the simulator's resend of a state it has not seen answered
  (the answer is on the way, or the planner still waits for the goal): ignored without a warning
  (``resent_states``).
- **Watchdog** (steady wall clock, so it fires even when a dead simulator stops ``/clock``): when no
  new state has arrived for ``state_timeout`` s since the last state or command, it publishes a zero
  Twist (again every ``state_timeout`` s while stale). In lockstep it only logs (info): the simulator does
  not move without a command, and an unrequested command would be taken as the answer to the next
  state.

A state that arrives before any goal waits for the goal (the goal and the first state travel on
different topics, in either order), and is answered with a zero Twist if no goal comes within
``state_timeout``. A zero Twist is also published when the robot is within ``goal_tolerance`` of
the goal, and when the input or the policy fails (the reason is logged, never a traceback). A policy
or model that cannot be loaded ends the node at start-up with one line and exit code 2, unless
``require_policy`` is false (then it stays up and publishes zero velocity only).
"""
from __future__ import annotations

import gc
import inspect
import math
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from crowd_sim_node.config import KINEMATICS, SCENARIOS, TIME_STEP, SimConfig
from msg_adapters import (crowd_markers, odometry_to_robot, pointcloud_to_humans, pose_stamped_to_goal,
                          status_to_diagnostic_array, time_to_ns, velocity_to_twist)
from msg_adapters import topics as T
from msg_adapters.cdr import odometry_from_cdr, pointcloud_from_cdr
from msg_adapters.detections import pose_array_to_points, sensor_to_world
from msg_adapters.robot import WORLD_FRAMES
from msg_adapters.stamps import ns_to_time

from ..common.registry import POLICY_NAMES, method
from ..common.settings import PlannerConfig
from ..methods import make_policy
from ..schema import require_non_negative, require_one_of, require_positive
from ..tracking import PeopleTracker, TrackerConfig
from .params import declare_params_or_destroy, params_from
from .spin import run_node

POLICY_CHOICES = POLICY_NAMES
CONTROL_PERIOD_S = TIME_STEP
LATENCIES_KEPT = 10_000
"""Decision latencies the node keeps (for tests and benchmarks), the latest ones: 40 minutes at 4 decisions a second."""
"""The RL time step, s (ROS time)."""
MAX_WARM_HUMANS = 50
"""Crowd sizes 0..this are answered by prebuilt decisions from the first state on (larger ones run eagerly)."""

CONFIG_HEADER = """\
planner node (sg_dqn_nav/ros/planner_node.py): the declared defaults, generated from PlannerNodeSettings
(python -m sg_dqn_nav.ros.config_files --write config). Against the simulator add
  -p use_sim_time:=true   (and -p lockstep:=true for a lockstep simulator).
"""


#: Where the planner's crowd comes from (``PlannerNodeSettings.people_input``).
PEOPLE_INPUTS = ("cloud", "detections")


@dataclass(frozen=True)
class PlannerNodeSettings:
    """The planner node's parameters (the one schema: ROS parameters and config/planner.yaml come from here)."""

    policy: str = "sg_dqn"
    """'sg_dqn' (graph attention + planning), 'dueling_dqn' (trained at d = 0), 'lm_sarl', 'mp_rgl' (value network +
    one-step lookahead) or 'orca'"""
    model: str = ""
    """checkpoint of a learned policy; '' = the policy's shipped model of the scenario"""
    scenario: str = "simple"
    """scenario the model was trained for: 'simple' or 'complex'"""
    planning_depth: int = -1
    """SG-DQN planning depth d; -1 = the policy's default (sg_dqn 1, dueling_dqn 0)"""
    planning_width: int = PlannerConfig.width
    """SG-DQN planning width k (actions expanded per level)"""
    robot_kinematics: str = "holonomic"
    """'holonomic' (cmd_vel linear.x, linear.y) or 'unicycle' (a differential-drive base: linear.x and angular.z);
    a model trained for another robot is refused"""
    rotation_constraint: float = math.pi
    """unicycle: the largest turn in one control step, rad (the model's)"""
    enable_stamped_cmd_vel: bool = False
    """publish /cmd_vel as geometry_msgs/TwistStamped (Nav2's name; what Jazzy's diff_drive_controller takes),
    stamped with the answered state's time and base_frame_id; false = Twist (what crowd_sim and the recorder read)"""
    base_frame_id: str = "base_link"
    """the robot's body frame: the frame of the stamped commands"""
    people_input: str = "cloud"
    """'cloud': the crowd from /humans (sensor_msgs/PointCloud2 x, y, vx, vy, radius, id in the odometry frame);
    'detections': people from people_detections (geometry_msgs/PoseArray, positions only, in a sensor frame or a
    world frame), tracked into the crowd (sg_dqn_nav.tracking: ids, velocities, births and deaths)"""
    sensor_x: float = 0.0
    """detections: the sensor's mount in the body frame, m (used when the detections' frame is not map / odom)"""
    sensor_y: float = 0.0
    """m"""
    sensor_yaw: float = 0.0
    """rad"""
    person_radius: float = 0.3
    """detections: the radius given to every tracked person, m"""
    robot_radius: float = 0.3
    """robot radius, m"""
    v_pref: float = 1.0
    """robot preferred (and top) speed, m/s"""
    state_timeout: float = 0.5
    """wall seconds without a new state after which a zero Twist is published"""
    goal_tolerance: float = 0.3
    """distance to the goal under which the command is zero, m"""
    lockstep: bool = False
    """answer states only (no control timer, no watchdog zeros): for a lockstep simulator"""
    threads: int = 1
    """torch intra-op threads for the learned policies (one small decision per step)"""
    autostart: bool = True
    """configure and activate at start-up (a plain node, `ros2 run sg_dqn_nav planner`); false = wait in the
    unconfigured state for a lifecycle manager (~/change_state: configure, activate, deactivate, cleanup)"""
    require_policy: bool = True
    """exit at start-up (code 2, one line) when the policy or its model cannot be loaded: a robot must not run a
    planner that is not there; false = stay up, publish zero velocity"""

    def __post_init__(self) -> None:
        require_one_of("policy", self.policy, POLICY_CHOICES)
        require_one_of("scenario", self.scenario, SCENARIOS)
        require_one_of("robot_kinematics", self.robot_kinematics, KINEMATICS)
        require_one_of("people_input", self.people_input, PEOPLE_INPUTS)
        require_positive("person_radius", self.person_radius)
        if not 0.0 < self.rotation_constraint <= math.pi:
            raise ValueError(f"rotation_constraint must be in (0, pi] rad, got {self.rotation_constraint}")
        if self.planning_depth < -1:
            raise ValueError(f"planning_depth must be >= -1, got {self.planning_depth}")
        for name in ("planning_width", "robot_radius", "v_pref", "state_timeout", "threads"):
            require_positive(name, getattr(self, name))
        require_non_negative("goal_tolerance", self.goal_tolerance)


PARAMS = params_from(PlannerNodeSettings)


class PolicyUnavailable(RuntimeError):
    """The policy (or its model) could not be built and ``require_policy`` is true."""


def build_policy(name: str, scenario: str, model: str, planning_depth: int, planning_width: int,
                 robot_radius: float, v_pref: float, robot_kinematics: str = "holonomic",
                 rotation_constraint: float = math.pi):
    """:func:`sg_dqn_nav.methods.make_policy` with the node's parameters (planning arguments are
    passed only if this build's ``make_policy`` takes them)."""
    cfg = SimConfig.for_scenario(scenario, robot_radius=robot_radius, robot_v_pref=v_pref,
                                 robot_kinematics=robot_kinematics, rotation_constraint=rotation_constraint)
    accepted = inspect.signature(make_policy).parameters
    kwargs = {}
    if method(name).learned:
        if "planning_depth" in accepted:
            kwargs["planning_depth"] = None if planning_depth < 0 else planning_depth
        if "planning_width" in accepted:
            kwargs["planning_width"] = planning_width
    return make_policy(name, cfg, model or None, **kwargs)


class PlannerNode(LifecycleNode):
    """Answers each crowd state with a velocity command (see the module docstring).

    A lifecycle node, as a Nav2-style bring-up expects: **configure** builds and warms the policy and creates the
    topics (a policy that cannot be built fails the transition with one line, unless ``require_policy`` is false:
    then it configures with zero velocity only), **activate** starts answering states and the timers,
    **deactivate** publishes one zero command and stops answering, **cleanup** / **shutdown** release the topics
    and the policy. ``autostart`` (default) configures and activates at construction, as a plain node."""

    def __init__(self, **kwargs) -> None:
        super().__init__("planner", **kwargs)
        self.p = p = declare_params_or_destroy(self, PARAMS)
        self._turn_period = CONTROL_PERIOD_S if p.robot_kinematics == "unicycle" else None
        """A unicycle robot is commanded linear.x and angular.z over one control step (msg_adapters.robot)."""
        self.latencies_ms: deque[float] = deque(maxlen=LATENCIES_KEPT)
        """Wall time from the arrival of the completing state message to the publish, per decision (the latest
        LATENCIES_KEPT: a planner that runs for days must not grow)."""
        self.policy = None
        self.policy_error = ""
        self.warm_buckets: list[int] = []
        """Crowd-size buckets whose decision was prebuilt at start-up (learned policies)."""
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._active = False
        self._topics: list = []  # what configure created and cleanup destroys
        self._timers: list = []  # what activate created and deactivate destroys
        self._reset_state()
        if p.autostart:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                self.destroy_node()
                raise PolicyUnavailable(self._configure_error)
            self.trigger_activate()

    def _reset_state(self) -> None:
        self._odom = self._humans = None          # latest messages
        self._odom_ns = self._humans_ns = -1      # and their stamps
        self._goal: np.ndarray | None = None
        self._answered_ns = -1                    # stamp of the last answered state (the newer of its two)
        self._answered_odom_ns = self._answered_humans_ns = -1  # each topic's stamp in that state
        self._last_cmd = Twist()
        self._last_activity: int | None = None    # steady ns of the last state or command
        self._stale = False
        self.stale_messages = 0
        """State messages refused as stale (backwards or repeated stamps)."""
        self.resent_states = 0
        """Lockstep: messages of the latest state received again (the simulator's resends), ignored."""
        self._tracker = PeopleTracker(TrackerConfig(radius=self.p.person_radius))
        self._tracked_ns = -1  # stamp of the last detections the tracker took

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state) -> TransitionCallbackReturn:
        p = self.p
        self.policy_error, self._configure_error = "", ""
        try:
            if method(p.policy).learned:
                import torch

                torch.set_num_threads(p.threads)
            self.policy = build_policy(p.policy, p.scenario, p.model, p.planning_depth, p.planning_width,
                                       p.robot_radius, p.v_pref, p.robot_kinematics, p.rotation_constraint)
            warm_up = getattr(self.policy, "warm_up", None)
            if warm_up is not None:  # every decision path built before "ready": no crowd size pays a build
                t0 = time.perf_counter()
                self.warm_buckets = warm_up(MAX_WARM_HUMANS)
                self.get_logger().info(f"decisions for 0..{MAX_WARM_HUMANS} humans prebuilt "
                                       f"(buckets {self.warm_buckets}) in {time.perf_counter() - t0:.2f} s")
        except Exception as exc:  # noqa: BLE001 - any failure to build must leave a safe node (or none)
            self.policy = None
            self.policy_error = f"{type(exc).__name__}: {exc}"
            what = f"cannot build policy {p.policy!r} (model {p.model or 'shipped'!r}): {self.policy_error}"
            if p.require_policy:
                self._configure_error = f"{what} (set require_policy:=false to run with zero velocity)"
                if not p.autostart:  # (at autostart the executable prints it, once, as it exits)
                    self.get_logger().error(self._configure_error)
                return TransitionCallbackReturn.FAILURE
            self.get_logger().error(f"{what}; publishing zero velocity only")

        self._cmd_pub = self.create_publisher(TwistStamped if p.enable_stamped_cmd_vel else Twist, T.CMD_VEL,
                                              T.CMD_QOS)
        self._info_pub = self.create_publisher(T.TOPICS[T.PLANNER_INFO].msg_type, T.PLANNER_INFO, T.LATCHED_QOS)
        self._attention_pub = self.create_publisher(T.TOPICS[T.PLANNER_MARKERS].msg_type, T.PLANNER_MARKERS,
                                                    T.MARKER_QOS)
        self._topics = [self._cmd_pub, self._info_pub, self._attention_pub]
        # Raw, read by msg_adapters.cdr: the same fields as rclpy's messages in a tenth of the time (lockstep 1.09x)
        self._topics.append(self.create_subscription(T.TOPICS[T.ODOM].msg_type, T.ODOM, self._on_odom_raw,
                                                     T.PLANNER_STATE_QOS, raw=True))
        if p.people_input == "detections":  # the detections take the crowd's place in a state
            self._topics.append(self.create_subscription(T.TOPICS[T.PEOPLE].msg_type, T.PEOPLE, self._on_humans,
                                                         T.PLANNER_STATE_QOS))
        else:
            self._topics.append(self.create_subscription(T.TOPICS[T.HUMANS].msg_type, T.HUMANS, self._on_humans_raw,
                                                         T.PLANNER_STATE_QOS, raw=True))
        self._topics.append(self.create_subscription(T.TOPICS[T.GOAL].msg_type, T.GOAL, self._on_goal,
                                                     T.LATCHED_QOS))
        self._publish_info()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        p = self.p
        self._timers = [self.create_timer(min(0.1, p.state_timeout / 2), self._on_watchdog, clock=self._wall)]
        if not p.lockstep:  # node clock: sim time if use_sim_time
            self._timers.append(self.create_timer(CONTROL_PERIOD_S, self._on_control_timer))
        self._active = True
        if self.policy is not None:
            self.get_logger().info(f"policy {p.policy} ready ({p.scenario}); answering states on "
                                   f"{self.resolve_topic_name(T.ODOM)} + {self.resolve_topic_name(T.HUMANS)}")
        self._on_state()  # a complete state that arrived while inactive
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._stop()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if self._active:
            self._stop()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _stop(self) -> None:
        """One zero command, then no more commands and no timers."""
        self._active = False
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []
        self._last_cmd = Twist()
        self._send(self._last_cmd)

    def _release(self) -> None:
        for entity in self._topics:
            (self.destroy_publisher if hasattr(entity, "publish") else self.destroy_subscription)(entity)
        self._topics = []
        self.policy, self.warm_buckets = None, []
        self._reset_state()

    # --------------------------------------------------------------- inputs
    def _on_odom_raw(self, raw: bytes) -> None:
        try:
            msg = odometry_from_cdr(raw)
        except ValueError as exc:  # the reader's only error: a message that does not parse
            self._refuse(T.ODOM, exc)
            return
        self._on_odom(msg)

    def _on_humans_raw(self, raw: bytes) -> None:
        try:
            msg = pointcloud_from_cdr(raw)
        except ValueError as exc:
            self._refuse(T.HUMANS, exc)
            return
        self._on_humans(msg)

    def _refuse(self, topic: str, exc: ValueError) -> None:
        """An unreadable state message: not obeyed (outside lockstep the robot stops), one warning per 5 s."""
        self.get_logger().warn(f"ignoring {topic}: {exc}" + ("" if self.p.lockstep else "; zero velocity"),
                               throttle_duration_sec=5.0)
        if not self.p.lockstep and self._answered_ns >= 0:
            self._publish_zero()

    def _on_odom(self, msg) -> None:
        ns = time_to_ns(msg.header.stamp)
        if self._is_stale(T.ODOM, ns, self._odom_ns, self._answered_odom_ns):
            return
        self._odom, self._odom_ns = msg, ns
        self._on_state()

    def _on_humans(self, msg) -> None:
        ns = time_to_ns(msg.header.stamp)
        if self._is_stale(T.HUMANS, ns, self._humans_ns, self._answered_humans_ns):
            return
        self._humans, self._humans_ns = msg, ns
        self._on_state()

    def _is_stale(self, topic: str, ns: int, previous_ns: int, answered_ns: int) -> bool:
        """A message no newer than this topic's message in the last answered state, or a repeat of the
        previous one, is stale: it is not obeyed, it does not count as fresh for the watchdog, and (outside
        lockstep) the robot stops."""
        if ns > answered_ns and ns != previous_ns:
            return False
        if self.p.lockstep and ns == previous_ns:
            # A lockstep simulator resends a state it has waited STATE_RESEND_S for (a planner that matched
            # late may have missed it). This planner holds it already: answered (the command is on its way)
            # or waiting for its pair or the goal. Nothing is wrong.
            self.resent_states += 1
            return True
        why = "repeats the previous stamp" if ns == previous_ns else "is not newer than the last answered one"
        self.stale_messages += 1
        self.get_logger().warn(
            f"stale {topic}: stamp {ns / 1e9:.3f} s {why} ({max(answered_ns, previous_ns) / 1e9:.3f} s; a clock "
            f"that went back or a replayed message): " + ("ignored (lockstep)" if self.p.lockstep else "zero velocity"),
            throttle_duration_sec=5.0)
        if not self.p.lockstep and self._answered_ns >= 0:
            self._publish_zero()
        return True

    def _on_goal(self, msg) -> None:
        try:
            self._goal = pose_stamped_to_goal(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignoring goal: {exc}")
            return
        if self.policy is not None:
            self.policy.reset()
        self._tracker.reset()  # a new goal: a new episode (the simulator's people start elsewhere)
        self._tracked_ns = -1
        self.get_logger().debug(f"new goal {self._goal}")
        self._on_state()  # a state that waited for its goal

    def _on_state(self) -> None:
        if not self._active or self._odom is None or self._humans is None:
            return  # (inactive: the latest state is kept, and answered when the node is activated)
        self._touch()
        if self._odom_ns == self._humans_ns and self._odom_ns > self._answered_ns and self._goal is not None:
            self._answer()

    # ------------------------------------------------------------- deciding
    def _answer(self) -> None:
        """Decide on the latest odometry + crowd and publish the command."""
        t0 = time.perf_counter()
        self._answered_ns = max(self._odom_ns, self._humans_ns)
        self._answered_odom_ns, self._answered_humans_ns = self._odom_ns, self._humans_ns
        twist, decided = self._decide()
        self._send(twist, self._answered_ns)
        self._last_cmd = twist
        if decided is not None:  # the attention markers go out after the command
            self._publish_attention(*decided)
        self.latencies_ms.append((time.perf_counter() - t0) * 1e3)
        self._touch()

    def _decide(self) -> tuple[Twist, tuple[np.ndarray, np.ndarray] | None]:
        """(command, the (robot, humans) state the policy decided on, or None for a zero command)."""
        if self.policy is None:
            self.get_logger().error(f"no policy ({self.policy_error}): zero velocity", throttle_duration_sec=5.0)
            return Twist(), None
        if self._goal is None:
            self.get_logger().warn(f"no goal on {self.resolve_topic_name(T.GOAL)} yet: zero velocity",
                                   throttle_duration_sec=5.0)
            return Twist(), None
        try:
            robot = odometry_to_robot(self._odom, self._goal, self.p.robot_radius, self.p.v_pref)
            humans = self._crowd(robot)
            if math.dist(robot[0:2], self._goal) < self.p.goal_tolerance:
                return Twist(), None
            velocity = np.asarray(self.policy.predict(robot, humans), dtype=np.float64)
            if velocity.shape != (2,) or not np.isfinite(velocity).all():
                raise ValueError(f"policy returned {velocity!r}, expected a finite (vx, vy)")
            speed = float(np.hypot(*velocity))
            if speed > self.p.v_pref:
                velocity = velocity * (self.p.v_pref / speed)
            twist = velocity_to_twist(velocity, float(robot[8]), self._turn_period)
        except Exception as exc:  # noqa: BLE001 - a bad state or a failing policy must stop the robot
            self.get_logger().error(f"cannot plan ({type(exc).__name__}: {exc}): zero velocity",
                                    throttle_duration_sec=1.0)
            return Twist(), None
        return twist, (robot, humans)

    def _crowd(self, robot: np.ndarray) -> np.ndarray:
        """The crowd (N, 5) of the current state: the point cloud's, or the people tracked from the detections
        (brought from their sensor frame into the odometry frame with the robot's pose of the same stamp and the
        sensor's mount; the tracker takes each stamp once)."""
        if self.p.people_input == "cloud":
            return pointcloud_to_humans(self._humans)[0]
        points = pose_array_to_points(self._humans)
        if self._humans.header.frame_id not in WORLD_FRAMES:
            points = sensor_to_world(points, robot[0:2], float(robot[8]),
                                     (self.p.sensor_x, self.p.sensor_y, self.p.sensor_yaw))
        if self._humans_ns > self._tracked_ns:
            dt = 0.0 if self._tracked_ns < 0 else (self._humans_ns - self._tracked_ns) / 1e9
            self._tracker.update(points, dt)
            self._tracked_ns = self._humans_ns
        return self._tracker.humans()[0]

    def _publish_attention(self, robot: np.ndarray, humans: np.ndarray) -> None:
        attention = getattr(self.policy, "attention", None)
        if attention is None or self._attention_pub.get_subscription_count() == 0:
            return
        try:
            weights = np.asarray(attention(robot, humans), dtype=np.float64).reshape(-1)
            # SGDQNPolicy.attention gives the robot row over [self, humans...]: the markers take the humans'.
            per_human = weights[1:] if weights.shape[0] == humans.shape[0] + 1 else weights
            self._attention_pub.publish(crowd_markers(robot, humans, self._answered_ns, attention=per_human))
        except ValueError as exc:  # weights that do not fit the crowd: display only (the command is out)
            self.get_logger().warn(f"no attention markers: {exc}", throttle_duration_sec=10.0)

    # --------------------------------------------------------------- timers
    def _on_control_timer(self) -> None:
        if self._odom is None or self._humans is None or self._stale:
            return
        if max(self._odom_ns, self._humans_ns) > self._answered_ns:
            self._answer()
        else:
            self._send(self._last_cmd)

    def _send(self, twist: Twist, stamp_ns: int | None = None) -> None:
        """Publish a command: the Twist itself, or (``enable_stamped_cmd_vel``) a TwistStamped in the body frame
        stamped ``stamp_ns`` (the answered state's time; default the node's clock, for repeats and stops)."""
        if not self.p.enable_stamped_cmd_vel:
            self._cmd_pub.publish(twist)
            return
        msg = TwistStamped()
        msg.header.stamp = ns_to_time(self.get_clock().now().nanoseconds if stamp_ns is None else stamp_ns)
        msg.header.frame_id = self.p.base_frame_id
        msg.twist = twist
        self._cmd_pub.publish(msg)

    def _on_watchdog(self) -> None:
        if self._last_activity is None:
            return  # nothing received yet: nothing to stop
        age = (self._wall.now().nanoseconds - self._last_activity) / 1e9
        if age <= self.p.state_timeout:
            return
        if self._goal is None and max(self._odom_ns, self._humans_ns) > self._answered_ns:
            self._answer()  # the state waited state_timeout for a goal: answer it (zero velocity)
            return
        if not self._stale and self.p.lockstep:
            # the simulator sets the pace (it pauses while it flushes at its exit): news, not a fault
            self.get_logger().info(f"no state for {age:.2f} s (wall): waiting (lockstep)")
        elif not self._stale:
            self.get_logger().warn(f"no state for {age:.2f} s (wall): publishing zero velocity")
        self._stale = True
        self._last_activity = self._wall.now().nanoseconds
        if not self.p.lockstep:
            self._publish_zero()

    def _publish_zero(self) -> None:
        """Stop the robot: a zero command, which the control timer then repeats (not the last moving one)."""
        self._last_cmd = Twist()
        self._send(self._last_cmd)

    def _touch(self) -> None:
        self._last_activity = self._wall.now().nanoseconds
        self._stale = False

    def _publish_info(self) -> None:
        p = self.p
        level = DiagnosticStatus.OK if self.policy is not None else DiagnosticStatus.ERROR
        message = "ready" if self.policy is not None else f"policy unavailable: {self.policy_error}"
        values = {"policy": p.policy, "model": p.model, "scenario": p.scenario, "planning_depth": p.planning_depth,
                  "planning_width": p.planning_width, "lockstep": p.lockstep}
        self._info_pub.publish(status_to_diagnostic_array("planner", message, values,
                                                          self.get_clock().now().nanoseconds, level))


def _ready_and_frozen() -> PlannerNode:
    """The node, then what is alive at start-up (torch, the model, the prebuilt decisions: it stays alive)
    taken out of the garbage collector's view, so that a full collection, which would scan all of it, cannot
    stall a decision (p99 state->command latency 3.6 -> 3.3 ms, benchmarks/bench_ros.py, docs/results.md).
    In the executable only: a process that builds many nodes (the tests) would pin their garbage."""
    node = PlannerNode()
    gc.collect()
    gc.freeze()
    return node


def main(args: list[str] | None = None) -> int:
    return run_node("planner", _ready_and_frozen, args, user_errors=(PolicyUnavailable,))


if __name__ == "__main__":
    sys.exit(main())
