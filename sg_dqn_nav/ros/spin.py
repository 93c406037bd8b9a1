"""``spin``: rclpy's spin, with a shutdown that races the executor reported as a shutdown.

A SIGINT/SIGTERM that arrives while the executor is building its wait set makes rclpy 7.1.6 raise
``RCLError: failed to initialize wait set: the given context is not valid`` instead of
``ExternalShutdownException`` (seen with the recorder under SIGTERM); both mean "shut down", and
every ``main`` must still exit 0.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.task import Future

from .executor import LeanExecutor

EXECUTOR_ENV = "SG_DQN_NAV_EXECUTOR"
"""Environment variable: ``lean`` (default, :class:`LeanExecutor`) or ``rclpy`` (rclpy's
``SingleThreadedExecutor``), for every node of this package's executables."""


EXECUTORS = {"lean": LeanExecutor, "rclpy": SingleThreadedExecutor}


def executor_class() -> type[SingleThreadedExecutor]:
    """The executor class chosen by ``EXECUTOR_ENV``. :raises ValueError: for another value."""
    choice = os.environ.get(EXECUTOR_ENV, "lean")
    if choice not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV}={choice!r}: expected one of {', '.join(EXECUTORS)}")
    return EXECUTORS[choice]


def make_executor(context) -> SingleThreadedExecutor:
    """The executor our executables spin in (see ``EXECUTOR_ENV``)."""
    return executor_class()(context=context)


def spin(node: Node, until: Future | None = None) -> None:
    """Spin ``node`` until shutdown, or until the future ``until`` is done.

    :raises ExternalShutdownException: when the context was shut down (by a signal), however rclpy noticed.
    """
    executor = make_executor(node.context)
    executor.add_node(node)
    try:
        if until is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(until)
    except _rclpy.RCLError:
        if node.context.ok():
            raise
        raise ExternalShutdownException() from None
    finally:
        executor.remove_node(node)
        executor.shutdown()


def _spin_then_drain(node: Node, received: Callable[[Node], int], missing: Callable[[Node], bool], drain_s: float,
                     quiet_s: float = 0.02) -> None:
    """Spin until SIGINT/SIGTERM, then take what the middleware still holds: until ``quiet_s`` has passed
    without a new message and ``missing(node)`` (messages known to be on their way) is false, or ``drain_s``
    passed (a publisher that never pauses, a resend that never comes). The signals only set a
    flag (rclpy's own handlers are off, so the context stays valid while draining). A callback that is not a
    message (the recorder's 0.2 s timer) does not end the drain: ending it on the first spin that took no
    message lost the last two episode reports of a recorder that had fallen behind (CI, 2026-12-24)."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    executor = make_executor(node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
        start = last_message = time.monotonic()
        count = received(node)
        while node.context.ok() and time.monotonic() - start < drain_s:
            executor.spin_once(timeout_sec=quiet_s)
            now = time.monotonic()
            if received(node) != count:
                count, last_message = received(node), now
            elif now - last_message >= quiet_s and not missing(node):
                break  # the queues are empty
    finally:
        executor.remove_node(node)
        executor.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_node(name: str, make_node: Callable[[], Node], args: list[str] | None = None,
             until: Callable[[Node], Future] | None = None, on_done: Callable[[Node], int] | None = None,
             on_exit: Callable[[Node], None] | None = None, user_errors: tuple[type[Exception], ...] = (),
             drain: tuple[Callable[[Node], int], Callable[[Node], bool], float] | None = None) -> int:
    """The Jazzy ``main`` shape shared by every executable: init, build, spin, exit 0 on Ctrl-C/SIGTERM.

    :param until: the future that ends the spin (default: spin until shutdown).
    :param on_done: after a spin that ended by itself, returns the exit code.
    :param on_exit: always run before the node is destroyed (e.g. close a bag).
    :param user_errors: exceptions reported as one line with exit code 2, like an invalid parameter.
    :param drain: (messages received so far, messages known to be missing, seconds): on SIGINT/SIGTERM keep
        taking messages until the count stops changing and nothing is known to be missing (at most that long)
        before ``on_exit`` (the recorder: nothing DDS still holds or resends is lost).
    :return: the process exit code.
    """
    try:
        executor_class()
    except ValueError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    if drain is not None:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        if drain is not None:
            _spin_then_drain(node, *drain)
        else:
            spin(node, until=until(node) if until else None)
            if on_done is not None:
                code = on_done(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterException as exc:
        print(f"{name}: invalid parameter: {exc}", file=sys.stderr)
        code = 2
    except user_errors as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
