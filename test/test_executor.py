"""LeanExecutor (sg_dqn_nav/ros/executor.py) runs what rclpy's SingleThreadedExecutor runs, for every kind of
entity our nodes have, and hands the rest to rclpy. One rclpy Context and ROS_DOMAIN_ID per test; bounded spins,
no sleeps."""
import os
import signal
import threading
import time

import pytest

pytest.importorskip("rclpy")

from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from sg_dqn_nav.ros.executor import LeanExecutor  # noqa: E402
from sg_dqn_nav.ros.spin import EXECUTOR_ENV, _spin_then_drain, run_node  # noqa: E402
from sg_dqn_nav.ros.testing import ros_context, spin_until  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def context():
    with ros_context() as (ctx, _):
        yield ctx


def _lean(context, *nodes) -> LeanExecutor:
    executor = LeanExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def test_messages_timers_and_message_info_are_delivered_in_order(context):
    a, b = Node("a", context=context), Node("b", context=context)
    plain, with_info, raw, ticks = [], [], [], []
    b.create_subscription(String, "t", lambda m: plain.append(m.data), 10)
    b.create_subscription(String, "t", lambda m, info: with_info.append((m.data, info)), 10)
    b.create_subscription(String, "t", raw.append, 10, raw=True)
    a.create_timer(0.001, lambda: ticks.append(1))
    pub = a.create_publisher(String, "t", 10)
    executor = _lean(context, a, b)
    spin_until(executor, lambda: pub.get_subscription_count() == 3, what="matching")
    for i in range(5):
        pub.publish(String(data=str(i)))
    spin_until(executor, lambda: len(plain) == len(with_info) == len(raw) == 5 and len(ticks) >= 3,
               what="5 messages on each subscription and 3 timer calls")
    assert plain == [m for m, _ in with_info] == ["0", "1", "2", "3", "4"]
    assert all(info["source_timestamp"] > 0 for _, info in with_info)
    assert all(isinstance(r, bytes) and r.endswith(b"4\x00") is (i == 4) for i, r in enumerate(raw))
    assert executor.fallback_spins == 0  # all of it on the lean path


def test_parameter_services_answer_a_client_in_another_executor(context):
    server, client_node = Node("server", context=context), Node("client", context=context)
    server.declare_parameter("answer", 42)
    lean = _lean(context, server)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [lean.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        client = client_node.create_client(GetParameters, "/server/get_parameters")
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(GetParameters.Request(names=["answer"]))
        other = SingleThreadedExecutor(context=context)
        other.add_node(client_node)
        other.spin_until_future_complete(future, timeout_sec=10)
    finally:
        stop.set()
        spinner.join(10)
    assert future.done() and future.result().values[0].integer_value == 42


def test_entities_created_or_destroyed_while_spinning_are_picked_up(context):
    a = Node("a", context=context)
    executor = _lean(context, a)
    executor.spin_once(timeout_sec=0)
    got = []
    sub = a.create_subscription(String, "late", lambda m: got.append(m.data), 10)
    pub = a.create_publisher(String, "late", 10)
    spin_until(executor, lambda: pub.get_subscription_count() == 1, what="matching")
    pub.publish(String(data="first"))
    spin_until(executor, lambda: got == ["first"], what="the new subscription's message")
    a.destroy_subscription(sub)
    pub.publish(String(data="second"))
    for _ in range(5):
        executor.spin_once(timeout_sec=0.01)  # a destroyed subscription is not waited on (no InvalidHandle)
    assert got == ["first"]


def test_an_entity_destroyed_by_a_callback_is_skipped_if_it_was_ready_too(context):
    """Two subscriptions ready after one wait; the first one's callback destroys the second: its queued turn
    is skipped (rclpy's executor skips an invalid handle the same way), nothing raises."""
    a = Node("a", context=context)
    got, subs = [], {}

    def first(msg):
        got.append(("first", msg.data))
        a.destroy_subscription(subs["second"])

    subs["first"] = a.create_subscription(String, "one", first, 10)
    subs["second"] = a.create_subscription(String, "two", lambda m: got.append(("second", m.data)), 10)
    pubs = [a.create_publisher(String, name, 10) for name in ("one", "two")]
    executor = _lean(context, a)
    executor.spin_once(timeout_sec=0)  # builds the wait set
    spin_until(executor, lambda: all(p.get_subscription_count() == 1 for p in pubs), what="matching")
    ready = False
    while not ready:  # publish both, then wait until one wait finds both ready
        for p in pubs:
            p.publish(String(data="x"))
        executor._ready.clear()
        ready = executor._wait(1_000_000_000) and len(executor._ready) == 2
        got.clear() if not ready else None
    for _ in range(3):
        executor.spin_once(timeout_sec=0.01)
    assert got == [("first", "x")]


def test_spin_until_future_complete_returns_on_the_future_and_on_its_timeout(context):
    a = Node("a", context=context)
    done = Future()
    a.create_timer(0.01, lambda: done.done() or done.set_result("ok"))
    executor = _lean(context, a)
    executor.spin_until_future_complete(done, timeout_sec=10)
    assert done.result() == "ok"
    never = Future()
    executor.spin_until_future_complete(never, timeout_sec=0.05)  # returns: bounded by the timeout
    assert not never.done()


def test_a_future_awaited_through_many_callbacks_gets_one_wake_up_callback(context):
    """rclpy 7.1.6's spin_once_until_future_complete adds a done callback to the future at every call: crowd_sim,
    spun until its ``done`` future, grew about 16 kB an episode (benchmarks/bench_memory.py)."""
    a = Node("a", context=context)
    done, ticks = Future(), []
    a.create_timer(0.001, lambda: ticks.append(1) if len(ticks) < 200 else done.done() or done.set_result("ok"))
    executor = _lean(context, a)
    executor.spin_until_future_complete(done, timeout_sec=20)
    assert done.result() == "ok" and len(ticks) == 200
    pending = Future()
    for _ in range(300):
        executor.spin_once_until_future_complete(pending, timeout_sec=0.0)
    # (the callbacks a future will call: private in rclpy, read here because the leak is their number)
    assert len(pending._callbacks) == 1


def test_coroutine_callbacks_and_qos_events_go_through_rclpy(context):
    a, b = Node("a", context=context), Node("b", context=context)
    got, events = [], []

    async def on_message(msg):
        got.append(msg.data)

    b.create_subscription(String, "co", on_message, 10)
    pub = a.create_publisher(String, "co", 10)
    # A reliable reader and a best-effort writer: an incompatible-QoS event on the reader.
    b.create_subscription(String, "qos", lambda m: None, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
                          event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    a.create_publisher(String, "qos", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    executor = _lean(context, a, b)
    spin_until(executor, lambda: pub.get_subscription_count() == 1 and events, what="matching and the QoS event")
    pub.publish(String(data="async"))
    spin_until(executor, lambda: got == ["async"], what="the coroutine callback")
    assert executor.fallback_spins > 0  # the coroutine callback made it use rclpy's path
    assert events[0].total_count >= 1
    # Once the coroutine callback is gone, it is back on its own path, and nothing is lost on the way.
    b.destroy_subscription(next(s for s in b.subscriptions if s.topic_name == "/co"))
    plain = []
    b.create_subscription(String, "co", lambda m: plain.append(m.data), 10)
    spin_until(executor, lambda: pub.get_subscription_count() == 1, what="matching again")
    fallbacks = executor.fallback_spins
    for i in range(3):
        pub.publish(String(data=str(i)))
    spin_until(executor, lambda: plain == ["0", "1", "2"], what="three messages")
    assert executor.fallback_spins == fallbacks


def test_services_join_a_wait_only_when_housekeeping_is_due(context):
    """Messages are taken at every wait; a service request waits for the next housekeeping wait (services and
    QoS events are polled every housekeeping_period_s), then it is answered."""
    server, client_node = Node("server", context=context), Node("client", context=context)
    server.declare_parameter("answer", 42)
    got = []
    server.create_subscription(String, "t", lambda m: got.append(m.data), 10)
    pub = client_node.create_publisher(String, "t", 10)
    client = client_node.create_client(GetParameters, "/server/get_parameters")
    lean = LeanExecutor(context=context, housekeeping_period_s=3600.0)
    lean.add_node(server)
    other = SingleThreadedExecutor(context=context)
    other.add_node(client_node)
    lean.spin_once(timeout_sec=0)  # a housekeeping wait: the next one is an hour away
    assert client.wait_for_service(timeout_sec=10)  # (discovery: the executor plays no part)
    spin_until(lean, lambda: pub.get_subscription_count() == 1, what="matching")
    future = client.call_async(GetParameters.Request(names=["answer"]))
    for i in range(3):  # published after the request
        pub.publish(String(data=str(i)))
    spin_until(lean, lambda: len(got) == 3, what="three messages between housekeeping waits")
    for _ in range(5):
        lean.spin_once(timeout_sec=0.01)
        other.spin_once(timeout_sec=0.01)
    assert not future.done()
    lean._next_housekeeping_ns = 0  # housekeeping due now
    deadline = time.monotonic() + 10
    while not future.done() and time.monotonic() < deadline:
        lean.spin_once(timeout_sec=0.01)
        other.spin_once(timeout_sec=0.01)
    assert future.done() and future.result().values[0].integer_value == 42
    assert got == ["0", "1", "2"]


@pytest.mark.parametrize("period", [-0.1, float("nan")])
def test_a_bad_housekeeping_period_is_refused(context, period):
    with pytest.raises(ValueError, match="housekeeping_period_s"):
        LeanExecutor(context=context, housekeeping_period_s=period)


def test_an_unknown_executor_choice_is_one_line_and_exit_2(monkeypatch, capsys):
    monkeypatch.setenv(EXECUTOR_ENV, "fastest")
    assert run_node("planner", lambda: pytest.fail("no node is built"), []) == 2
    err = capsys.readouterr().err
    assert "SG_DQN_NAV_EXECUTOR='fastest'" in err and "lean" in err and "Traceback" not in err


def test_the_drain_at_sigint_takes_every_queued_message_though_a_timer_fires_between_them(context):
    """At SIGINT a node with ``drain`` (the recorder) keeps taking messages until none came for the quiet
    period. A timer callback is not the end of the queue: the first drain stopped at the first spin that took
    no message, which a 0.2 s timer made likely, and lost the last episode reports of a lagging recorder."""
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sender, recorder = Node("sender", context=context), Node("recorder", context=context)
    received = []
    recorder.create_subscription(String, "t", lambda m: received.append(m.data), reliable)
    interrupted = []

    def tick():  # always ready (1 ms): without the fix the drain ends at the first tick
        if not interrupted:
            interrupted.append(True)
            os.kill(os.getpid(), signal.SIGINT)

    recorder.create_timer(0.001, tick)
    pub = sender.create_publisher(String, "t", reliable)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the subscription never matched"
        time.sleep(0.01)
    for i in range(300):
        pub.publish(String(data=str(i)))
    assert pub.wait_for_all_acked(Duration(seconds=10))  # all 300 wait in the recorder's reader
    _spin_then_drain(recorder, lambda node: len(received), lambda node: False, drain_s=10.0)
    assert interrupted and received == [str(i) for i in range(300)]
