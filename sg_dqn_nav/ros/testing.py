"""Helpers for in-process ROS tests and benchmarks: an isolated context, bounded spinning, a probe.

Every wait is bounded and raises :class:`SpinTimeout` with what was being waited for; nothing sleeps.
(Not ``TimeoutError``: that is an ``OSError``, which ``domain_coordinator.domain_id()`` would swallow.)
"""
from __future__ import annotations

import gc
import random
import time
from contextlib import contextmanager, suppress
from typing import Callable, Iterator

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from msg_adapters import goal_to_pose_stamped, humans_to_pointcloud, robot_to_odometry
from msg_adapters import topics as T


class SpinTimeout(AssertionError):
    """A bounded wait ran out."""


class _RotatingDomains:
    """domain_coordinator selector that keeps moving on (1..100) across calls: consecutive tests get
    different domains, so that nothing left of one test's graph can reach the next one."""

    def __init__(self) -> None:
        self._next = random.randrange(100)

    def __call__(self) -> int:
        self._next += 1
        return self._next % 100 + 1


_DOMAINS = _RotatingDomains()


@contextmanager
def ros_context(args: list[str] | None = None) -> Iterator[tuple[rclpy.Context, int]]:
    """A fresh rclpy Context on a ROS_DOMAIN_ID of its own (domain_coordinator), shut down on exit.

    On exit every node still alive in the context is destroyed first: a node outlives its context's
    shutdown (with its DDS participant and transient-local history) until it is destroyed.
    """
    import domain_coordinator

    reservation = domain_coordinator.domain_id(selector=_DOMAINS)
    domain = reservation.__enter__()
    try:
        context = rclpy.Context()
        rclpy.init(args=args, context=context, domain_id=domain)
        try:
            yield context, domain
        finally:
            for obj in gc.get_objects():
                if issubclass(type(obj), Node) and obj.context is context:  # (type(): no __class__ hooks)
                    with suppress(Exception):
                        obj.destroy_node()
            rclpy.try_shutdown(context=context)
    finally:
        # Never pass the body's exception in: domain_id() retries on any OSError (FileNotFoundError...).
        reservation.__exit__(None, None, None)


def params(**values) -> list[Parameter]:
    """``parameter_overrides`` from keyword arguments."""
    return [Parameter(name, value=value) for name, value in values.items()]


def spin_until(executor: Executor, predicate: Callable[[], bool], timeout_s: float = 10.0,
               what: str = "condition") -> None:
    """Spin ``executor`` until ``predicate()`` is true; SpinTimeout after ``timeout_s`` wall seconds."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise SpinTimeout(f"{what} not reached within {timeout_s} s")
        executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))


def spin_future(executor: Executor, future: Future, timeout_s: float = 10.0, what: str = "future"):
    """Spin until ``future`` completes and return its result; SpinTimeout otherwise."""
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    if not future.done():
        raise SpinTimeout(f"{what} not completed within {timeout_s} s")
    return future.result()


def matched(publisher, subscription) -> bool:
    """Both ends of an in-process connection see each other (the writer alone seeing the reader is
    not enough: a reader that has not matched the writer yet drops what it is sent)."""
    return publisher.get_subscription_count() > 0 and subscription.get_publisher_count() > 0


def subscription_of(node: Node, topic: str):
    """``node``'s subscription to ``topic`` (relative or resolved name)."""
    name = node.resolve_topic_name(topic)
    return next(s for s in node.subscriptions if s.topic_name == name)


def publisher_of(node: Node, topic: str):
    name = node.resolve_topic_name(topic)
    return next(p for p in node.publishers if p.topic_name == name)


def executor_with(context: rclpy.Context, *nodes: Node) -> SingleThreadedExecutor:
    """The executables' executor (``spin.make_executor``: LeanExecutor unless SG_DQN_NAV_EXECUTOR says) with
    ``nodes`` added, so that in-process tests run what the processes run."""
    from .spin import make_executor

    executor = make_executor(context)
    for node in nodes:
        executor.add_node(node)
    return executor


class StateProbe(Node):
    """Plays the simulator's side towards a planner: publishes states and goals, collects commands.

    Publishes ``odom``, ``humans`` (STATE_QOS) and ``goal_pose`` (LATCHED_QOS); subscribes
    ``cmd_vel`` (SIM_CMD_QOS, like the simulator; ``stamped``: as TwistStamped). ``next_command()`` returns a Future
    for the next command to arrive.
    """

    def __init__(self, stamped: bool = False, **kwargs) -> None:
        super().__init__("state_probe", **kwargs)
        self.odom_pub = self.create_publisher(T.TOPICS[T.ODOM].msg_type, T.ODOM, T.STATE_QOS)
        self.humans_pub = self.create_publisher(T.TOPICS[T.HUMANS].msg_type, T.HUMANS, T.STATE_QOS)
        self.goal_pub = self.create_publisher(T.TOPICS[T.GOAL].msg_type, T.GOAL, T.LATCHED_QOS)
        self.commands: list = []
        self.command_times: list[float] = []
        self._waiters: list[tuple[Future, Callable]] = []
        from geometry_msgs.msg import TwistStamped

        cmd_type = TwistStamped if stamped else T.TOPICS[T.CMD_VEL].msg_type
        self.cmd_sub = self.create_subscription(cmd_type, T.CMD_VEL, self._on_cmd, T.SIM_CMD_QOS)

    def matched_with(self, planner: Node) -> bool:
        """State topics and commands are connected both ways with ``planner`` (a node in this process)."""
        return (matched(self.odom_pub, subscription_of(planner, T.ODOM))
                and matched(self.humans_pub, subscription_of(planner, T.HUMANS))
                and matched(publisher_of(planner, T.CMD_VEL), self.cmd_sub))

    def publish_state(self, robot, humans, stamp_ns: int) -> None:
        self.odom_pub.publish(robot_to_odometry(robot, stamp_ns))
        self.humans_pub.publish(humans_to_pointcloud(humans, stamp_ns))

    def publish_goal(self, goal, stamp_ns: int = 0) -> None:
        self.goal_pub.publish(goal_to_pose_stamped(goal, stamp_ns))

    def next_command(self, where: Callable = lambda twist: True) -> Future:
        """A Future for the next command (satisfying ``where``) received from now on."""
        future = Future()
        self._waiters.append((future, where))
        return future

    def _on_cmd(self, msg) -> None:
        self.commands.append(msg)
        self.command_times.append(time.perf_counter())
        for future, where in list(self._waiters):
            if where(msg):
                future.set_result(msg)
                self._waiters.remove((future, where))
