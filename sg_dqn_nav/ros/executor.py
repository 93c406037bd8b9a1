"""``LeanExecutor``: rclpy's single-threaded executor without the per-callback overhead.

Why: in lockstep every step is a handful of messages through three processes, and rclpy 7.1.6's
``SingleThreadedExecutor`` spends most of a node's CPU on itself, not on the callbacks (py-spy of the
three nodes, docs/results.md): for every wait it gathers the nodes' entities, enters each handle, builds a
new ``WaitSet``, and for every callback it wraps the call in a ``Task`` coroutine whose end triggers the
executor's guard condition, so every message costs a second, empty wait.

What it does instead, with the same observable behaviour for what our nodes use (synchronous
subscription, timer, service and guard-condition callbacks; raw subscriptions and message info; any callback
group): the entity lists are cached and rebuilt only when a node gains or loses an
entity or the node set changes (rclpy triggers the executor's guard on both), one ``WaitSet`` is reused, the
ready entities of one wait are queued and run one per :meth:`spin_once` call (as rclpy does), each taken
and called directly. A ready waitable (a QoS event such as an incompatible-QoS report) runs through rclpy's
own handler; pending tasks (``create_task``, a future's done callbacks), service clients and coroutine
callbacks (``async def``) make it hand the whole spin to ``SingleThreadedExecutor``.

Services and QoS events are housekeeping here (the parameter services are 7 of a node's ~11 entities, the
events 2 per publisher and subscription): they join a wait at most every ``housekeeping_period_s``
(default 0.05 s; a wait without them ends by then), so a parameter request or an incompatible-QoS report
is served up to that much later, and the many waits in between (a lockstep planner waits ~2000 times a
second) skip them: each event costs a wait ~1 us of CPU, about a third of the planner's wait. ``0`` puts
them into every wait, as rclpy does.
"""
from __future__ import annotations

import inspect
import time
import weakref
from collections import deque
from typing import Callable

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutObject
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec

_SUBSCRIPTION, _TIMER, _SERVICE, _GUARD, _WAITABLE = range(5)


class LeanExecutor(SingleThreadedExecutor):
    """A drop-in ``SingleThreadedExecutor`` (``spin``, ``spin_once``, ``spin_until_future_complete``)."""

    def __init__(self, *, context=None, housekeeping_period_s: float = 0.05) -> None:
        super().__init__(context=context)
        if not housekeeping_period_s >= 0:
            raise ValueError(f"housekeeping_period_s must be >= 0, got {housekeeping_period_s!r}")
        self._housekeeping_ns = int(housekeeping_period_s * 1e9)
        self._next_housekeeping_ns = 0         # monotonic time of the next wait with services and events
        self._signature: tuple | None = None   # what the cached entity lists were built from
        self._entities: list = []              # (kind, entity) in rclpy's dispatch order
        self._pointers: list = []              # their handles' pointers (what the wait set reports)
        self._waitables: list = []             # (_WAITABLE, (waitable, node))
        self._native = True                    # False: some entity needs rclpy's path
        self._wait_set = None
        self._ready: deque = deque()           # (kind, entity) ready after the last wait, not yet run
        self._wakes_me: weakref.WeakSet = weakref.WeakSet()  # futures that already wake this executor when done
        self.fallback_spins = 0
        """Spins handed to rclpy's own implementation (see the module docstring)."""

    # ----------------------------------------------------------------- cache
    def _current_signature(self, nodes) -> tuple:
        return tuple((id(n), tuple(map(id, n.subscriptions)), tuple(map(id, n.timers)), tuple(map(id, n.services)),
                      tuple(map(id, n.guards)), tuple(map(id, n.waitables)), tuple(map(id, n.clients))) for n in nodes)

    def _rebuild(self, nodes, signature: tuple) -> None:
        entities, waitables, native = [], [], True
        for node in nodes:  # rclpy's order: waitables, then per node timers, subscriptions, guards, services
            waitables += [(_WAITABLE, (w, node)) for w in node.waitables]
            entities += [(_TIMER, t) for t in node.timers]
            entities += [(_SUBSCRIPTION, s) for s in node.subscriptions]
            entities += [(_GUARD, g) for g in node.guards]
            entities += [(_SERVICE, s) for s in node.services]
            native = native and not any(True for _ in node.clients)
        native = native and not any(inspect.iscoroutinefunction(e.callback) for _, e in entities if e.callback)
        counts = [sum(1 for kind, _ in entities if kind == k) for k in (_SUBSCRIPTION, _TIMER, _SERVICE, _GUARD)]
        events = sum(w.get_num_entities().num_events for _, (w, _) in waitables)
        others = [w.get_num_entities() for _, (w, _) in waitables]
        if any(c.num_subscriptions or c.num_guard_conditions or c.num_timers or c.num_clients or c.num_services
               for c in others):
            native = False  # a waitable with entities of its own (an action server, say): rclpy's path
        self._entities, self._waitables, self._native, self._signature = entities, waitables, native, signature
        self._pointers = [e.handle.pointer for _, e in entities]  # read once: a handle may be destroyed later
        self._wait_set = _rclpy.WaitSet(counts[0], counts[3] + 2, counts[1], 0, counts[2], events,
                                        self._context.handle)
        self._ready.clear()

    # ------------------------------------------------------------------ spin
    def spin_once_until_future_complete(self, future, timeout_sec=None) -> None:
        """:meth:`spin_once` until ``future`` is done. rclpy 7.1.6 adds a wake-up callback to the future on every
        call: a future awaited through a whole run (crowd_sim's ``done``, by ``spin_until_future_complete``)
        collected one per callback run, about 16 kB an episode of the simulator's memory. Once per future here."""
        if future not in self._wakes_me:
            future.add_done_callback(lambda _: self.wake())
            self._wakes_me.add(future)
        self._spin_once_impl(timeout_sec, future.done)

    def _spin_once_impl(self, timeout_sec=None, wait_condition: Callable[[], bool] = lambda: False) -> None:
        if self._ready:
            self._run(*self._ready.popleft())
            return
        nodes = self.get_nodes()
        signature = self._current_signature(nodes)
        if signature != self._signature:
            self._signature = None
            try:
                self._rebuild(nodes, signature)
            except InvalidHandle:  # an entity destroyed by another thread meanwhile: rebuild on the next spin
                return
        if not self._native or self._pending_tasks():
            self.fallback_spins += 1
            super()._spin_once_impl(timeout_sec, wait_condition)
            return
        if self._cb_iter is not None:  # back from rclpy's path: drop its generator and what its last wait found
            self._cb_iter.close()      # (ready subscriptions, timers, services stay ready for our wait; guard
            self._cb_iter = None       # conditions fire once, so the ones it marked are triggered again)
            for node in nodes:
                for guard in node.guards:
                    if guard._executor_triggered:
                        guard._executor_triggered = False
                        guard.trigger()
        if isinstance(timeout_sec, TimeoutObject):
            timeout_sec = timeout_sec.timeout
        timeout_ns = timeout_sec_to_nsec(timeout_sec)
        deadline = None if timeout_ns < 0 else time.monotonic_ns() + timeout_ns
        while not self._is_shutdown and not wait_condition():
            left = -1 if deadline is None else max(0, deadline - time.monotonic_ns())
            if self._wait(left):
                self._run(*self._ready.popleft())
                return
            if deadline is not None and time.monotonic_ns() >= deadline:
                return  # timed out
            if self._current_signature(self.get_nodes()) != self._signature:
                return  # woken because an entity or a node came or went: the next spin rebuilds

    def _pending_tasks(self) -> bool:
        with self._tasks_lock:
            self._tasks = [t for t in self._tasks if not t[0].done()]
            return bool(self._tasks)

    def _wait(self, timeout_ns: int) -> bool:
        """One wait on every cached entity; queue what is ready. :return: something to run."""
        ws = self._wait_set
        ws.clear_entities()
        now = time.monotonic_ns()
        housekeeping = now >= self._next_housekeeping_ns
        if housekeeping:
            self._next_housekeeping_ns = now + self._housekeeping_ns
        elif timeout_ns < 0 or timeout_ns > self._next_housekeeping_ns - now:
            timeout_ns = self._next_housekeeping_ns - now  # back in time for the next housekeeping wait
        try:
            for kind, entity in self._entities:
                handle = entity.handle
                if kind == _SUBSCRIPTION:
                    ws.add_subscription(handle)
                elif kind == _TIMER:
                    ws.add_timer(handle)
                elif kind == _SERVICE:
                    if housekeeping:
                        ws.add_service(handle)
                else:
                    ws.add_guard_condition(handle)
            if housekeeping:
                for _, (waitable, _) in self._waitables:
                    waitable.add_to_wait_set(ws)
        except InvalidHandle:  # destroyed by another thread since the lists were cached: rebuild them
            self._signature = None
            return False
        ws.add_guard_condition(self._guard.handle)
        ws.add_guard_condition(self._sigint_gc.handle)
        with self._context.handle:
            ws.wait(timeout_ns)
        if self._is_shutdown:
            return False
        if not self._context.ok():
            raise ExternalShutdownException()
        if housekeeping:
            self._ready.extend(item for item in self._waitables if item[1][0].is_ready(ws))
        ready = {_SUBSCRIPTION: set(ws.get_ready_entities("subscription")),
                 _TIMER: set(ws.get_ready_entities("timer")),
                 _SERVICE: set(ws.get_ready_entities("service")) if housekeeping else set(),
                 _GUARD: set(ws.get_ready_entities("guard_condition"))}
        self._ready.extend((kind, e) for (kind, e), pointer in zip(self._entities, self._pointers)
                           if pointer in ready[kind])
        return bool(self._ready)

    def _run(self, kind: int, entity) -> None:
        """Take the entity's data and call its callback (rclpy's _take_* and handler, without the Task)."""
        if kind == _WAITABLE:  # rare (QoS events): rclpy's own handler, as its executor runs it
            waitable, node = entity
            handler = self._make_handler(waitable, node, self._take_waitable)
            handler()
            self._pending_tasks()  # drop the finished task
            if handler.exception() is not None:
                raise handler.exception()
            return
        group = entity.callback_group
        if not group.beginning_execution(entity):
            return
        try:
            if kind == _GUARD:
                if entity.callback is not None:
                    entity.callback()
                return
            try:
                with entity.handle:  # InvalidHandle: destroyed since the wait (by a callback, say): skip it
                    if kind == _SUBSCRIPTION:
                        taken = entity.handle.take_message(entity.msg_type, entity.raw)
                    elif kind == _TIMER:
                        # rclpy's workaround for cancelled timers: only a timer that is ready is called
                        taken = entity.handle.is_timer_ready() and (entity.handle.call_timer() or True)
                    else:
                        taken = entity.handle.service_take_request(entity.srv_type.Request)
            except InvalidHandle:
                return
            if kind == _SUBSCRIPTION:
                if taken is not None:
                    if entity._callback_type is Subscription.CallbackType.MessageOnly:
                        entity.callback(taken[0])
                    else:
                        entity.callback(*taken)
            elif kind == _TIMER:
                if taken:
                    entity.callback()
            elif taken[1] is not None:  # a service request and its header
                request, header = taken
                entity.send_response(entity.callback(request, entity.srv_type.Response()), header)
        finally:
            group.ending_execution(entity)
