"""msg_adapters: round trips and diagnostic errors, with no ROS graph (messages only)."""
import dataclasses
import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointField

from msg_adapters import (EpisodeReport, StepReport, crowd_markers, diagnostic_values, from_diagnostic_array,
                          goal_to_pose_stamped, humans_to_pointcloud, ns_to_time, odometry_to_robot,
                          pointcloud_to_humans, pose_stamped_to_goal, quaternion_to_yaw, robot_to_odometry,
                          stamp_from_cdr, status_to_diagnostic_array, time_to_ns, to_diagnostic_array,
                          twist_to_velocity, velocity_to_twist, yaw_to_quaternion)
from msg_adapters import topics as T

ROBOT = np.array([0.5, -3.2, 0.3, 0.8, 0.3, 0.0, 4.0, 1.0, math.pi / 2])
HUMANS = np.array([[1.0, 2.0, -0.5, 0.1, 0.3], [-2.5, 0.25, 0.0, 0.9, 0.35], [3.0, -1.0, 0.2, -0.2, 0.3]])


def test_stamp_round_trip_and_bad_time():
    for ns in (0, 1, 250_000_000, 12_345_678_901_234):
        assert time_to_ns(ns_to_time(ns)) == ns
    with pytest.raises(ValueError, match=">= 0"):
        ns_to_time(-1)


def test_odometry_round_trip_keeps_the_world_frame_state():
    odom = robot_to_odometry(ROBOT, 1_250_000_000)
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert time_to_ns(odom.header.stamp) == 1_250_000_000
    back = odometry_to_robot(odom, ROBOT[5:7], radius=0.3, v_pref=1.0)
    np.testing.assert_allclose(back, ROBOT, atol=1e-12)


def test_odometry_twist_is_in_the_body_frame():
    # Heading pi/2 (the simulated robot): world +y is body +x.
    odom = robot_to_odometry(np.array([0, 0, 0.0, 1.0, 0.3, 0, 4, 1, math.pi / 2]), 0)
    assert odom.twist.twist.linear.x == pytest.approx(1.0)
    assert odom.twist.twist.linear.y == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -2.0, 3.1])
def test_twist_round_trip_rotates_by_yaw(yaw):
    v = np.array([0.3, -0.7])
    twist = velocity_to_twist(v, yaw)
    assert math.hypot(twist.linear.x, twist.linear.y) == pytest.approx(math.hypot(*v))
    np.testing.assert_allclose(twist_to_velocity(twist, yaw), v, atol=1e-12)
    assert quaternion_to_yaw(type("Q", (), dict(zip("xyzw", yaw_to_quaternion(yaw))))) == pytest.approx(yaw)


@pytest.mark.parametrize("yaw", [0.0, 1.2, -2.9])
def test_a_unicycle_twist_is_a_speed_and_a_turn_rate_that_read_back(yaw):
    heading = yaw + 0.5
    v = 0.8 * np.array([math.cos(heading), math.sin(heading)])
    twist = velocity_to_twist(v, yaw, 0.25)
    assert twist.linear.x == pytest.approx(0.8) and twist.linear.y == 0.0
    assert twist.angular.z == pytest.approx(0.5 / 0.25)
    np.testing.assert_allclose(twist_to_velocity(twist, yaw, 0.25), v, atol=1e-12)
    stop = velocity_to_twist([0.0, 0.0], yaw, 0.25)
    assert (stop.linear.x, stop.angular.z) == (0.0, 0.0)
    backwards = velocity_to_twist(v, yaw, 0.25)
    backwards.linear.x = -0.3
    with pytest.raises(ValueError, match="drives forward only"):
        twist_to_velocity(backwards, yaw, 0.25)


def test_twist_serialized_by_rclpy_reads_back():
    from geometry_msgs.msg import Twist

    twist = deserialize_message(serialize_message(velocity_to_twist([1.0, 0.0], 0.0)), Twist)
    np.testing.assert_allclose(twist_to_velocity(twist, 0.0), [1.0, 0.0])


def test_bad_robot_inputs_say_what_is_wrong():
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        velocity_to_twist([1.0, 2.0, 3.0], 0.0)
    with pytest.raises(ValueError, match="NaN"):
        velocity_to_twist([math.nan, 0.0], 0.0)
    with pytest.raises(ValueError, match=r"shape \(9,\)"):
        robot_to_odometry(np.zeros(7), 0)
    odom = robot_to_odometry(ROBOT, 0)
    odom.pose.pose.orientation.w = odom.pose.pose.orientation.z = 0.0
    with pytest.raises(ValueError, match="unit quaternion"):
        odometry_to_robot(odom, (0, 4), 0.3, 1.0)
    odom = robot_to_odometry(ROBOT, 0, frame_id="base_link")
    with pytest.raises(ValueError, match="frame 'base_link'"):
        odometry_to_robot(odom, (0, 4), 0.3, 1.0)
    with pytest.raises(ValueError, match="positive"):
        odometry_to_robot(robot_to_odometry(ROBOT, 0), (0, 4), 0.0, 1.0)


def test_goal_round_trip_and_frame_check():
    msg = goal_to_pose_stamped((0.0, 4.0), 5, "map")
    np.testing.assert_array_equal(pose_stamped_to_goal(msg), [0.0, 4.0])
    msg.header.frame_id = "base_link"
    with pytest.raises(ValueError, match="no tf"):
        pose_stamped_to_goal(msg)


def test_humans_point_cloud_layout_and_round_trip():
    msg = humans_to_pointcloud(HUMANS, 7, ids=[4, 9, 2])
    assert [(f.name, f.offset, f.datatype) for f in msg.fields] == [
        ("x", 0, PointField.FLOAT32), ("y", 4, PointField.FLOAT32), ("vx", 8, PointField.FLOAT32),
        ("vy", 12, PointField.FLOAT32), ("radius", 16, PointField.FLOAT32), ("id", 20, PointField.UINT32)]
    assert (msg.height, msg.width, msg.point_step, msg.row_step, len(msg.data)) == (1, 3, 24, 72, 72)
    humans, ids = pointcloud_to_humans(deserialize_message(serialize_message(msg), type(msg)))
    np.testing.assert_allclose(humans, HUMANS, rtol=1e-7)  # float32 on the wire
    np.testing.assert_array_equal(ids, [4, 9, 2])


def test_empty_crowd_is_a_cloud_of_width_zero():
    humans, ids = pointcloud_to_humans(humans_to_pointcloud(np.zeros((0, 5)), 0))
    assert humans.shape == (0, 5) and ids.shape == (0,)


def test_point_cloud_reader_accepts_float64_and_big_endian_layouts():
    msg = humans_to_pointcloud(HUMANS, 0)
    dtype = np.dtype({"names": ["radius", "x", "y", "vx", "vy"], "formats": [">f8"] * 5,
                      "offsets": [0, 8, 16, 24, 32], "itemsize": 40})
    points = np.zeros(3, dtype)
    for i, name in enumerate(("x", "y", "vx", "vy", "radius")):
        points[name] = HUMANS[:, i]
    msg.fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT64, count=1)
                  for n, o in zip(dtype.names, (0, 8, 16, 24, 32))]
    msg.is_bigendian, msg.point_step, msg.row_step, msg.data = True, 40, 120, points.tobytes()
    humans, ids = pointcloud_to_humans(msg)
    np.testing.assert_array_equal(humans, HUMANS)  # float64: exact
    np.testing.assert_array_equal(ids, [0, 1, 2])


def test_bad_point_clouds_say_what_is_wrong():
    with pytest.raises(ValueError, match=r"shape \(N, 5\)"):
        humans_to_pointcloud(np.zeros((3, 4)), 0)
    msg = humans_to_pointcloud(HUMANS, 0)
    msg.fields = [f for f in msg.fields if f.name != "vx"]
    with pytest.raises(ValueError, match=r"lacks field\(s\) \['vx'\]"):
        pointcloud_to_humans(msg)
    msg = humans_to_pointcloud(HUMANS, 0)
    msg.data = msg.data[:-4]
    with pytest.raises(ValueError, match="bytes of data"):
        pointcloud_to_humans(msg)
    msg = humans_to_pointcloud(HUMANS, 0, frame_id="base_link")
    with pytest.raises(ValueError, match="frame"):
        pointcloud_to_humans(msg)
    # a point_step too small for the declared fields: our message, not numpy's
    msg = humans_to_pointcloud(HUMANS, 0)
    msg.point_step, msg.row_step = 12, 12 * len(HUMANS)
    msg.data = msg.data[: 12 * len(HUMANS)]
    with pytest.raises(ValueError, match=r"does not fit in point_step 12"):
        pointcloud_to_humans(msg)


def test_reports_round_trip_exactly():
    step = StepReport(scenario="simple", phase="test", case_id=3, step=17, time=4.25, reward=0.1 * 3 - 1e-17,
                      min_separation=math.inf, discomfort=True, outcome="running")
    msg = deserialize_message(serialize_message(to_diagnostic_array(step, 4_250_000_000)),
                              type(to_diagnostic_array(step, 0)))
    assert from_diagnostic_array(msg, StepReport) == step
    assert msg.status[0].name == "crowd_sim/step" and msg.status[0].message == "running"
    episode = EpisodeReport(scenario="complex", phase="val", case_id=12, episode=2, outcome="collision",
                            time=7.5, steps=30, discomfort_steps=4, total_reward=-1.2345678901234567,
                            start_ns=1_000, end_ns=8_500_000_000, time_limit=30.0, time_step=0.25, v_pref=1.0)
    back = from_diagnostic_array(to_diagnostic_array(episode, episode.end_ns), EpisodeReport)
    assert back == episode
    assert to_diagnostic_array(episode, 0).status[0].level == b"\x02"  # ERROR for a collision


def test_bad_reports_are_refused():
    with pytest.raises(ValueError, match="outcome"):
        to_diagnostic_array(StepReport("simple", "test", 0, 1, 0.25, 0.0, 1.0, False, "crashed"), 0)
    msg = to_diagnostic_array(StepReport("simple", "test", 0, 1, 0.25, 0.0, 1.0, False, "running"), 0)
    with pytest.raises(ValueError, match="crowd_sim/episode"):
        from_diagnostic_array(msg, EpisodeReport)
    msg.status[0].values = [kv for kv in msg.status[0].values if kv.key != "reward"]
    with pytest.raises(ValueError, match="lacks key 'reward'"):
        from_diagnostic_array(msg, StepReport)
    msg = to_diagnostic_array(StepReport("simple", "test", 0, 1, 0.25, 0.0, 1.0, False, "running"), 0)
    next(kv for kv in msg.status[0].values if kv.key == "step").value = "one"
    with pytest.raises(ValueError, match="step='one' is not a valid int"):
        from_diagnostic_array(msg, StepReport)


def test_status_values_round_trip():
    msg = status_to_diagnostic_array("planner", "ready", {"policy": "orca", "planning_depth": -1}, 0)
    assert diagnostic_values(msg, "planner") == {"policy": "orca", "planning_depth": "-1"}
    with pytest.raises(ValueError, match="no DiagnosticStatus named 'x'"):
        diagnostic_values(msg, "x")


@pytest.mark.parametrize("msg", [
    robot_to_odometry(ROBOT, 12_750_000_000),
    humans_to_pointcloud(HUMANS, 12_750_000_000),
    goal_to_pose_stamped((0, 4), 12_750_000_000),
    to_diagnostic_array(StepReport("simple", "test", 0, 1, 0.25, 0.0, 1.0, False, "running"), 12_750_000_000),
    crowd_markers(ROBOT, HUMANS, 12_750_000_000),
], ids=lambda m: type(m).__name__)
def test_stamp_is_read_from_raw_cdr(msg):
    spec_type = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    assert stamp_from_cdr(serialize_message(msg), spec_type) == 12_750_000_000


def test_unstamped_and_non_cdr_messages():
    raw = serialize_message(velocity_to_twist([0, 0], 0))
    assert stamp_from_cdr(raw, "geometry_msgs/msg/Twist") is None
    with pytest.raises(ValueError, match="not a CDR message"):
        stamp_from_cdr(b"\x07\x07\x00\x00", "nav_msgs/msg/Odometry")


def test_markers_for_every_agent_and_attention():
    plain = crowd_markers(ROBOT, HUMANS, 0)
    namespaces = [m.ns for m in plain.markers]
    assert namespaces.count("humans") == 3 and namespaces.count("human_velocity") == 3
    assert {"robot", "robot_velocity", "goal"} <= set(namespaces)
    weighted = crowd_markers(ROBOT, HUMANS, 0, attention=[0.1, 0.7, 0.2])
    texts = [m.text for m in weighted.markers if m.ns == "attention"]
    assert texts == ["0.10", "0.70", "0.20"]
    with pytest.raises(ValueError, match="attention must be 3"):
        crowd_markers(ROBOT, HUMANS, 0, attention=[0.5, 0.5])


def test_topic_table_names_and_qos():
    assert T.TOPICS[T.GOAL].qos.durability.name == "TRANSIENT_LOCAL" and T.TOPICS[T.GOAL].qos.depth == 1
    assert T.TOPICS[T.ODOM].type_name == "nav_msgs/msg/Odometry"
    assert T.spec_for("/crowd_sim/step").name == T.STEP and T.spec_for("/robot1/odom").name == T.ODOM
    with pytest.raises(ValueError, match="unknown topic"):
        T.spec_for("/scan")


@pytest.mark.parametrize("frame_id, child_frame_id", [("odom", "base_link"), ("", ""), ("map", "b"), ("abcdefg", "xy")])
def test_state_cdr_writers_give_what_rclpy_serializes(frame_id, child_frame_id):
    """The simulator publishes these bytes (msg_adapters/cdr.py): every reader must decode exactly the message
    the builders make, for strings of every length modulo the alignment, crowds of 0..11 and any stamp.
    (Byte equality is not the test: Fast DDS leaves its alignment padding uninitialised.)"""
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2

    from msg_adapters.cdr import clock_cdr, odometry_cdr, pointcloud_cdr

    rng = np.random.default_rng(len(frame_id) * 7 + len(child_frame_id))
    for n in range(12):
        robot, humans = rng.normal(size=9) * 4, rng.normal(size=(n, 5)) * 4
        stamp = int(rng.integers(0, 2**31 * 10**9 - 1))
        odom = robot_to_odometry(robot, stamp, frame_id, child_frame_id)
        raw = odometry_cdr(robot, stamp, frame_id, child_frame_id)
        assert deserialize_message(raw, Odometry) == odom and len(raw) == len(serialize_message(odom))
        cloud = humans_to_pointcloud(humans, stamp, frame_id)
        raw = pointcloud_cdr(humans, stamp, frame_id)
        assert deserialize_message(raw, PointCloud2) == cloud and len(raw) == len(serialize_message(cloud))
        assert deserialize_message(clock_cdr(stamp), Clock) == Clock(clock=ns_to_time(stamp))


def test_report_cdr_gives_what_rclpy_serializes():
    """The simulator publishes its step and episode reports as these bytes: rclpy (and the recorder, the
    bag readers) must decode exactly to_diagnostic_array's message, for values of every length modulo 4."""
    from diagnostic_msgs.msg import DiagnosticArray

    from msg_adapters.cdr import report_cdr

    rng = np.random.default_rng(5)
    for i in range(40):
        step = StepReport(scenario="s" * (i % 5), phase="test"[: i % 4],
                          case_id=int(rng.integers(0, 10**i % 10**6 + 1)), step=i,
                          time=float(rng.normal()) * 10**(i % 7), reward=float(rng.normal()),
                          min_separation=math.inf if i % 3 == 0 else float(rng.random()), discomfort=bool(i % 2),
                          outcome=("running", "success", "collision", "timeout")[i % 4])
        episode = EpisodeReport(scenario="complex", phase="val", case_id=i, episode=i * 13, outcome="timeout",
                                time=30.0, steps=120, discomfort_steps=i, total_reward=float(rng.normal()),
                                start_ns=i, end_ns=10**i, time_limit=30.0, time_step=0.25, v_pref=1.0)
        stamp = int(rng.integers(0, 2**31 * 10**9 - 1))
        for report in (step, episode):
            raw, msg = report_cdr(report, stamp), to_diagnostic_array(report, stamp)
            assert deserialize_message(raw, DiagnosticArray) == msg and len(raw) == len(serialize_message(msg))
            assert from_diagnostic_array(deserialize_message(raw, DiagnosticArray), type(report)) == report
    with pytest.raises(ValueError, match="outcome"):
        report_cdr(dataclasses.replace(step, outcome="won"), 0)


def test_state_cdr_writers_refuse_what_the_builders_refuse():
    from msg_adapters.cdr import clock_cdr, odometry_cdr, pointcloud_cdr

    with pytest.raises(ValueError, match="NaN or inf"):
        odometry_cdr([0, 0, 0, math.nan, 0.3, 0, 4, 1, 0], 0)
    with pytest.raises(ValueError, match="shape"):
        odometry_cdr(np.zeros(8), 0)
    with pytest.raises(ValueError, match="NaN or inf"):
        pointcloud_cdr([[0, 0, math.inf, 0, 0.3]], 0)
    with pytest.raises(ValueError, match="shape"):
        pointcloud_cdr(np.zeros((2, 4)), 0)
    with pytest.raises(ValueError, match="float32"):
        pointcloud_cdr([[1e39, 0, 0, 0, 0.3]], 0)
    for bad in (-1, 2**31 * 10**9):
        with pytest.raises(ValueError, match="time"):
            clock_cdr(bad)


def _odometry_be(robot_like, stamp_ns, frame_id, child_frame_id) -> bytes:
    """A big-endian CDR Odometry written by hand (rclpy writes little-endian only)."""
    import struct

    px, py, yaw, vx, vy = robot_like
    out = bytearray(b"\x00\x00\x00\x00") + struct.pack(">iI", stamp_ns // 10**9, stamp_ns % 10**9)
    for text in (frame_id, child_frame_id):
        out += b"\x00" * (-(len(out) - 4) % 4)
        data = text.encode() + b"\x00"
        out += struct.pack(">I", len(data)) + data
    out += b"\x00" * (-(len(out) - 4) % 8)
    out += struct.pack(">7d", px, py, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) + bytes(36 * 8)
    out += struct.pack(">6d", vx, vy, 0.0, 0.0, 0.0, 0.0) + bytes(36 * 8)
    return bytes(out)


def test_state_cdr_readers_read_what_rclpy_reads():
    """The planner's raw subscriptions: for any publisher's Odometry / PointCloud2 (here rclpy's, with
    covariances and frames of every length, and a big-endian one) the readers give the adapters exactly what
    rclpy's deserialization gives them."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2

    from msg_adapters.cdr import odometry_from_cdr, pointcloud_from_cdr

    rng = np.random.default_rng(5)
    for n in range(12):
        frame = "map" if n % 2 else "odom"
        odom = robot_to_odometry(rng.normal(size=9), int(rng.integers(0, 10**15)), frame, "b" * n)
        odom.pose.covariance = rng.normal(size=36)
        odom.twist.twist.angular.z = float(rng.normal())
        raw = serialize_message(odom)
        ours, theirs = odometry_from_cdr(raw), deserialize_message(raw, Odometry)
        np.testing.assert_array_equal(odometry_to_robot(ours, (1.0, 2.0), 0.3, 1.0),
                                      odometry_to_robot(theirs, (1.0, 2.0), 0.3, 1.0))
        assert (time_to_ns(ours.header.stamp), ours.header.frame_id, ours.child_frame_id) == (
            time_to_ns(theirs.header.stamp), theirs.header.frame_id, theirs.child_frame_id)
        assert ours.twist.twist.angular.z == theirs.twist.twist.angular.z
        cloud = humans_to_pointcloud(rng.normal(size=(n, 5)), 7 + n, frame, ids=np.arange(n) * 3)
        raw = serialize_message(cloud)
        ours, theirs = pointcloud_from_cdr(raw), deserialize_message(raw, PointCloud2)
        for a, b in zip(pointcloud_to_humans(ours), pointcloud_to_humans(theirs)):
            np.testing.assert_array_equal(a, b)
        assert time_to_ns(ours.header.stamp) == 7 + n and ours.is_dense == theirs.is_dense
    # Float64 fields and big-endian data inside the cloud, as test_point_cloud_reader_accepts... builds them:
    cloud = humans_to_pointcloud(h64 := rng.normal(size=(3, 5)), 1)
    cloud.fields = [PointField(name=f, offset=8 * i, datatype=PointField.FLOAT64, count=1)
                    for i, f in enumerate(("x", "y", "vx", "vy", "radius"))]
    cloud.point_step, cloud.row_step, cloud.is_bigendian = 40, 120, True
    cloud.data = h64.astype(">f8").tobytes()
    np.testing.assert_array_equal(pointcloud_to_humans(pointcloud_from_cdr(serialize_message(cloud)))[0], h64)
    # A big-endian message:
    be = odometry_from_cdr(_odometry_be((1.5, -2.0, 0.7, 0.3, -0.1), 3 * 10**9 + 5, "odom", "base_link"))
    robot = odometry_to_robot(be, (0.0, 4.0), 0.3, 1.0)
    np.testing.assert_allclose(robot[[0, 1, 8]], [1.5, -2.0, 0.7], atol=1e-12)
    assert time_to_ns(be.header.stamp) == 3 * 10**9 + 5 and be.child_frame_id == "base_link"


def test_state_cdr_readers_refuse_cut_and_corrupt_messages_with_a_value_error():
    from msg_adapters.cdr import odometry_from_cdr, pointcloud_from_cdr

    rng = np.random.default_rng(6)
    messages = [(odometry_from_cdr, serialize_message(robot_to_odometry(rng.normal(size=9), 5))),
                (pointcloud_from_cdr, serialize_message(humans_to_pointcloud(rng.normal(size=(4, 5)), 5)))]
    for read, raw in messages:
        for cut in range(len(raw)):
            with pytest.raises(ValueError):
                read(raw[:cut])
        for _ in range(300):  # a few random bytes changed: a ValueError or a message, nothing else
            bad = bytearray(raw)
            for i in rng.integers(0, len(raw), size=3):
                bad[i] = int(rng.integers(0, 256))
            try:
                read(bytes(bad))
            except ValueError:
                pass


def test_detections_travel_in_the_sensor_frame_and_come_back_to_the_world():
    from msg_adapters.detections import (detections_to_pose_array, pose_array_to_points, sensor_to_world,
                                         world_to_sensor)

    world = np.array([[1.0, 2.0], [-3.0, 0.5]])
    robot_xy, yaw, mount = (0.5, -1.0), 0.7, (0.2, -0.1, math.pi / 2)
    sensor = world_to_sensor(world, robot_xy, yaw, mount)
    # by hand: the first person relative to the robot, in the body frame, then relative to the sensor
    rel = np.array([0.5, 3.0])
    body = np.array([math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1], -math.sin(yaw) * rel[0] + math.cos(yaw) * rel[1]])
    np.testing.assert_allclose(sensor[0], [body[1] + 0.1, -(body[0] - 0.2)], atol=1e-12)  # sensor turned +90 deg
    msg = detections_to_pose_array(sensor, 123, "base_laser")
    assert msg.header.frame_id == "base_laser" and len(msg.poses) == 2
    np.testing.assert_allclose(sensor_to_world(pose_array_to_points(msg), robot_xy, yaw, mount), world, atol=1e-12)
    assert pose_array_to_points(detections_to_pose_array(np.zeros((0, 2)), 0, "s")).shape == (0, 2)
    with pytest.raises(ValueError, match="NaN"):
        detections_to_pose_array([[math.nan, 0.0]], 0, "s")
