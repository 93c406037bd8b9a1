"""``player``: republishes a recorded bag's topics with ``/clock``, like ``ros2 bag play --clock``.

Publishes every topic of the bag (or of ``topics``) under its recorded name, with the QoS profile
of :mod:`msg_adapters.topics` for known topics (so ``/goal_pose`` stays transient-local) and
reliable depth 10 otherwise, the messages' raw CDR bytes untouched. With ``clock: true`` it
publishes ``/clock`` (CLOCK_QOS) itself, advancing to each message's bag time before the message,
and skips a recorded ``/clock``. Playback paces bag time at ``rate`` x wall time on a steady timer;
``rate: 0`` plays as fast as possible. After ``wait_for_subscribers`` matched subscriptions (summed
over its publishers) and ``delay`` seconds it starts, and :func:`main` returns 0 when the bag ends.
"""
from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from msg_adapters import ns_to_time
from msg_adapters import topics as T

from ..schema import require_non_negative
from .params import declare_params_or_destroy, params_from
from .spin import run_node

TICK_S = 0.005

CONFIG_HEADER = """\
player node (sg_dqn_nav/ros/player_node.py): the declared defaults, generated from PlayerSettings
(python -m sg_dqn_nav.ros.config_files --write config); set bag:=<folder>.
"""


@dataclass(frozen=True)
class PlayerSettings:
    """The player node's parameters (the one schema: ROS parameters and config/player.yaml come from here)."""

    bag: str = ""
    """the bag folder to play (required)"""
    rate: float = 1.0
    """bag seconds per wall second; 0 = as fast as possible"""
    clock: bool = True
    """publish /clock from the bag times (a recorded /clock is then skipped)"""
    topics: tuple[str, ...] = ("",)
    """topics to play (resolved names as recorded); [''] = all"""
    delay: float = 0.0
    """wall seconds to wait before playing (after the subscribers)"""
    wait_for_subscribers: int = 0
    """wait until the publishers have this many matched subscriptions in total before playing"""

    def __post_init__(self) -> None:
        for name in ("rate", "delay", "wait_for_subscribers"):
            require_non_negative(name, getattr(self, name))


PARAMS = params_from(PlayerSettings, required={"bag": "-p bag:=<folder written by the recorder>"})


def message_class(type_name: str) -> type:
    """``'nav_msgs/msg/Odometry'`` -> the rclpy message class."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


class PlayerNode(Node):
    """Plays one bag once (see the module docstring)."""

    def __init__(self, autostart: bool = True, **kwargs) -> None:
        """:param autostart: play once the subscribers and delay allow; False waits for :meth:`start`."""
        super().__init__("player", **kwargs)
        self._autostart = autostart
        self.p = p = declare_params_or_destroy(self, PARAMS)
        from rosbags.rosbag2 import Reader

        path = Path(p.bag)
        wanted = {t for t in p.topics if t}
        self.messages: list[tuple[int, str, bytes]] = []
        self._pubs = {}
        try:
            with Reader(path) as reader:
                connections = [c for c in reader.connections if (not wanted or c.topic in wanted)
                               and not (p.clock and c.topic == T.CLOCK)]
                for c in connections:
                    if c.topic not in self._pubs:
                        self._pubs[c.topic] = self.create_publisher(message_class(c.msgtype), c.topic,
                                                                    self._qos(c.topic))
                self.messages = [(t, c.topic, bytes(raw)) for c, t, raw in reader.messages(connections=connections)]
        except Exception as exc:  # rosbags raises ReaderError, FileNotFoundError, ...
            self.destroy_node()
            raise ValueError(f"cannot play {path}: {exc}") from exc
        self.messages.sort(key=lambda m: m[0])
        self._clock_pub = self.create_publisher(ClockMsg, T.CLOCK, T.CLOCK_QOS) if p.clock else None
        self.done = Future()
        """Completes with 0 when every message was played."""
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._created = self._wall.now().nanoseconds
        self._start_wall: int | None = None
        self._next = 0
        self._last_clock = -1
        self.create_timer(TICK_S, self._on_tick, clock=self._wall)
        self.get_logger().info(f"playing {len(self.messages)} messages on {len(self._pubs)} topics from {path}")

    @staticmethod
    def _qos(topic: str) -> QoSProfile:
        try:
            return T.spec_for(topic).qos
        except ValueError:
            return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    def start(self) -> None:
        """Start playing now (for a node built with ``autostart=False``)."""
        self._autostart = True
        if self._start_wall is None:
            self._start_wall = self._wall.now().nanoseconds

    def _ready(self) -> bool:
        if not self._autostart:
            return False
        matched = sum(pub.get_subscription_count() for pub in self._pubs.values())
        if self._clock_pub is not None:
            matched += self._clock_pub.get_subscription_count()
        return matched >= self.p.wait_for_subscribers

    def _on_tick(self) -> None:
        if self.done.done():
            return
        now = self._wall.now().nanoseconds
        if self._start_wall is None:
            if not self._ready():
                return
            self._start_wall = now + int(self.p.delay * 1e9)
        if now < self._start_wall:
            return
        if not self.messages:
            self.done.set_result(0)
            return
        t0 = self.messages[0][0]
        while self._next < len(self.messages):
            t, topic, raw = self.messages[self._next]
            if self.p.rate > 0 and now < self._start_wall + (t - t0) / self.p.rate:
                return
            if self._clock_pub is not None and t > self._last_clock:
                self._clock_pub.publish(ClockMsg(clock=ns_to_time(t)))
                self._last_clock = t
            self._pubs[topic].publish(raw)
            self._next += 1
        self.done.set_result(0)


def main(args: list[str] | None = None) -> int:
    return run_node("player", PlayerNode, args, until=lambda node: node.done, user_errors=(ValueError,))


if __name__ == "__main__":
    sys.exit(main())
