"""The planner and simulator nodes in-process: one rclpy Context and ROS_DOMAIN_ID per test, executors
spun until futures complete (bounded), no sleeps."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")

from rclpy.exceptions import InvalidParameterValueException  # noqa: E402

from crowd_sim_node.config import SimConfig  # noqa: E402
from sg_dqn_nav.ros.sim_node import PARAMS as SIM_PARAMS, CrowdSimNode  # noqa: E402
from msg_adapters import (StepReport, from_diagnostic_array, odometry_to_robot, pointcloud_to_humans,  # noqa: E402
                          time_to_ns, twist_to_velocity)
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.methods import make_policy  # noqa: E402
from sg_dqn_nav.ros.planner_node import PARAMS as PLANNER_PARAMS, PlannerNode  # noqa: E402
from sg_dqn_nav.ros.player_node import PARAMS as PLAYER_PARAMS  # noqa: E402
from sg_dqn_nav.ros.recorder_node import PARAMS as RECORDER_PARAMS  # noqa: E402
from sg_dqn_nav.ros.testing import (StateProbe, executor_with, params, ros_context, spin_future,  # noqa: E402
                                    spin_until)

pytestmark = pytest.mark.ros
CONFIG = Path(__file__).resolve().parents[1] / "config"

ROBOT = np.array([0.0, -4.0, 0.0, 0.0, 0.3, 0.0, 4.0, 1.0, math.pi / 2])
HUMANS = np.array([[0.2, -2.0, 0.0, -0.5, 0.3], [2.0, 1.0, -0.6, 0.0, 0.3]])


@pytest.fixture
def context():
    with ros_context() as (ctx, _):
        yield ctx


def _planner(context, **overrides):
    return PlannerNode(context=context, parameter_overrides=params(**{"policy": "orca", **overrides}))


def _one_command(context, planner, robot, humans, stamp_ns):
    """The planner's command to one state (robot (9,), humans (N, 5) at ``stamp_ns``) after the goal robot[5:7]."""
    probe = StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(robot[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    answer = probe.next_command()
    probe.publish_state(robot, humans, stamp_ns)
    return spin_future(executor, answer, what="a command")


def test_planner_answers_a_state_with_the_policy_command(context):
    planner, probe = _planner(context, lockstep=True), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    answer = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    twist = spin_future(executor, answer, what="a command")

    # The policy's own answer on the same (float32-rounded) crowd, in the world frame.
    from msg_adapters import humans_to_pointcloud, robot_to_odometry

    robot = odometry_to_robot(robot_to_odometry(ROBOT, 0), ROBOT[5:7], 0.3, 1.0)
    humans, _ = pointcloud_to_humans(humans_to_pointcloud(HUMANS, 0))
    expected = make_policy("orca", SimConfig()).predict(robot, humans)
    assert np.linalg.norm(expected) > 0.1
    np.testing.assert_allclose(twist_to_velocity(twist, math.pi / 2), expected, atol=1e-9)
    assert len(probe.commands) == 1 and len(planner.latencies_ms) == 1


@pytest.mark.parametrize("policy", ["lm_sarl", "mp_rgl"])
def test_planner_runs_the_value_baselines_from_their_checkpoints(context, tmp_path, policy):
    from sg_dqn_nav.methods import make_learner
    from sg_dqn_nav.training.config import TrainConfig

    sim = SimConfig.for_scenario("simple")
    model = make_learner(policy, TrainConfig(policy=policy), sim, [5]).save_seed_checkpoint(
        0, tmp_path / f"{policy}.pt", sim, {})
    planner, probe = _planner(context, policy=policy, model=str(model), lockstep=True), StateProbe(context=context)
    assert planner.policy.name == policy
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    answer = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    twist = spin_future(executor, answer, what="a command")
    from msg_adapters import humans_to_pointcloud, robot_to_odometry

    robot = odometry_to_robot(robot_to_odometry(ROBOT, 0), ROBOT[5:7], 0.3, 1.0)
    humans, _ = pointcloud_to_humans(humans_to_pointcloud(HUMANS, 0))
    expected = make_policy(policy, sim, str(model)).predict(robot, humans)
    np.testing.assert_allclose(twist_to_velocity(twist, math.pi / 2), expected, atol=1e-6)


def test_a_unicycle_planner_commands_a_speed_and_a_turn_its_model_chose(context, tmp_path):
    from sg_dqn_nav.methods import make_learner
    from sg_dqn_nav.training.train import policy_train_config

    sim = SimConfig.for_scenario("simple", robot_kinematics="unicycle", rotation_constraint=math.pi / 4)
    robot_kind = {"robot_kinematics": "unicycle", "rotation_constraint": math.pi / 4}
    cfg = policy_train_config("sg_dqn", "simple", 5, robot_kind)
    model = make_learner("sg_dqn", cfg, sim, [5]).save_seed_checkpoint(0, tmp_path / "u.pt", sim, {})
    refused = _planner(context, policy="sg_dqn", model=str(model), require_policy=False)
    assert refused.policy is None and "unicycle" in refused.policy_error  # a holonomic node refuses the model
    refused.destroy_node()
    planner = _planner(context, policy="sg_dqn", model=str(model), lockstep=True, **robot_kind)
    twist = _one_command(context, planner, ROBOT, HUMANS, 250_000_000)
    from msg_adapters import humans_to_pointcloud, robot_to_odometry

    robot = odometry_to_robot(robot_to_odometry(ROBOT, 0), ROBOT[5:7], 0.3, 1.0)
    humans, _ = pointcloud_to_humans(humans_to_pointcloud(HUMANS, 0))
    expected = make_policy("sg_dqn", sim, str(model)).predict(robot, humans)
    assert twist.linear.y == 0.0 and abs(twist.angular.z) * 0.25 <= math.pi / 4 + 1e-6
    np.testing.assert_allclose(twist_to_velocity(twist, ROBOT[8], 0.25), expected, atol=1e-6)


def test_a_stamped_planner_stamps_each_command_with_its_state_and_the_body_frame(context):
    from msg_adapters.stamps import time_to_ns as stamp_ns

    planner = _planner(context, lockstep=True, enable_stamped_cmd_vel=True, base_frame_id="base_footprint")
    probe = StateProbe(stamped=True, context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    for stamp in (250_000_000, 500_000_000):
        answer = probe.next_command()
        probe.publish_state(ROBOT, HUMANS, stamp)
        command = spin_future(executor, answer, what="a stamped command")
        assert stamp_ns(command.header.stamp) == stamp and command.header.frame_id == "base_footprint"
        assert math.hypot(*twist_to_velocity(command.twist, math.pi / 2)) > 0.1  # ORCA moves the robot


def test_planner_answers_each_stamp_once_and_waits_for_the_goal(context):
    planner, probe = _planner(context, lockstep=True), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    first = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 0)   # before any goal: the planner holds the state...
    probe.publish_goal(ROBOT[5:7])          # ...and answers it when the goal comes
    assert math.hypot(*twist_to_velocity(spin_future(executor, first), math.pi / 2)) > 0.1
    probe.publish_state(ROBOT, HUMANS, 0)   # the same stamp again: no second answer
    second = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    spin_future(executor, second, what="the answer to the next stamp")
    assert len(probe.commands) == 2


def test_stale_state_gives_zero_velocity(context):
    planner, probe = _planner(context, state_timeout=0.2), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    moving = probe.next_command(lambda t: math.hypot(t.linear.x, t.linear.y) > 0.1)
    probe.publish_state(ROBOT, HUMANS, 0)
    spin_future(executor, moving, what="a moving command")
    stop = probe.next_command(lambda t: t.linear.x == 0.0 and t.linear.y == 0.0)
    spin_future(executor, stop, timeout_s=5.0, what="a zero command once the state is stale")


def test_planner_refuses_to_start_without_its_policy(context, tmp_path):
    from sg_dqn_nav.ros.planner_node import PolicyUnavailable

    with pytest.raises(PolicyUnavailable, match="no_such_model.pt"):
        _planner(context, policy="sg_dqn", model=str(tmp_path / "no_such_model.pt"))
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(PolicyUnavailable, match="not a readable torch checkpoint"):
        _planner(context, policy="sg_dqn", model=str(corrupt))


def test_the_planner_executable_exits_2_with_one_line_without_its_model(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "sg_dqn_nav.ros.planner_node", "--ros-args", "-p", "policy:=sg_dqn",
                           "-p", f"model:={tmp_path / 'missing.pt'}"], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "missing.pt" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_planner_without_a_policy_publishes_zero_and_says_why(context):
    planner = _planner(context, model="no_such_model.pt", lockstep=True,
                       require_policy=False)  # orca takes no model: build fails
    assert planner.policy is None and "takes no" in planner.policy_error
    twist = _one_command(context, planner, ROBOT, HUMANS, 0)
    assert (twist.linear.x, twist.linear.y) == (0.0, 0.0)


def test_planner_survives_a_bad_crowd_message(context):
    planner, probe = _planner(context, lockstep=True), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    from msg_adapters import humans_to_pointcloud, robot_to_odometry

    bad = humans_to_pointcloud(HUMANS, 0)
    bad.fields = bad.fields[:2]  # no velocities: the adapter raises, the planner stops the robot
    answer = probe.next_command()
    probe.odom_pub.publish(robot_to_odometry(ROBOT, 0))
    probe.humans_pub.publish(bad)
    twist = spin_future(executor, answer)
    assert (twist.linear.x, twist.linear.y) == (0.0, 0.0)


def test_planner_stops_on_a_state_message_that_does_not_parse(context):
    """The planner reads /odom and /humans raw (msg_adapters.cdr); bytes that are no Odometry (a cut message)
    are refused with a warning: outside lockstep the robot stops at once, and the planner keeps answering
    good states afterwards."""
    from msg_adapters import humans_to_pointcloud, robot_to_odometry
    from rclpy.serialization import serialize_message

    # state_timeout 60 s: the zero below comes from the refusal, not from the watchdog
    planner, probe = _planner(context, lockstep=False, state_timeout=60.0), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    moving = probe.next_command(lambda t: t.linear.x != 0.0)
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    spin_future(executor, moving, what="a moving command")
    stopped = probe.next_command(lambda t: (t.linear.x, t.linear.y) == (0.0, 0.0))
    probe.odom_pub.publish(serialize_message(robot_to_odometry(ROBOT, 500_000_000))[:40])  # cut short
    spin_future(executor, stopped, what="the zero command")
    again = probe.next_command(lambda t: t.linear.x != 0.0)
    probe.odom_pub.publish(robot_to_odometry(ROBOT, 750_000_000))
    probe.humans_pub.publish(humans_to_pointcloud(HUMANS, 750_000_000))
    spin_future(executor, again, what="a command for the next good state")


def test_planner_stops_at_the_goal(context):
    planner, probe = _planner(context, lockstep=True), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    probe.publish_goal((0.0, -3.9))
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    answer = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 0)  # 0.1 m from the goal, within goal_tolerance 0.3
    twist = spin_future(executor, answer)
    assert (twist.linear.x, twist.linear.y) == (0.0, 0.0)


class _SimProbe:
    """Subscribes to the simulator's outputs in a test node."""

    def __init__(self, node):
        self.node, self.states, self.steps = node, {}, []
        node.create_subscription(T.TOPICS[T.ODOM].msg_type, T.ODOM,
                                 lambda m: self.states.setdefault(time_to_ns(m.header.stamp), m), T.STATE_QOS)
        node.create_subscription(T.TOPICS[T.HUMANS].msg_type, T.HUMANS, lambda m: None, T.STATE_QOS)
        node.create_subscription(T.TOPICS[T.STEP].msg_type, T.STEP,
                                 lambda m: self.steps.append(from_diagnostic_array(m, StepReport)), T.REPORT_QOS)
        self.cmd = node.create_publisher(T.TOPICS[T.CMD_VEL].msg_type, T.CMD_VEL, T.CMD_QOS)

    @property
    def odom(self):
        """One odometry per stamp (a lockstep simulator may resend an unanswered state)."""
        return list(self.states.values())


def test_sim_steps_on_a_command(context):
    from rclpy.node import Node

    from msg_adapters import velocity_to_twist

    sim = CrowdSimNode(context=context, parameter_overrides=params(lockstep=True, episodes=1, cmd_timeout=5.0))
    probe = _SimProbe(Node("sim_probe", context=context))
    executor = executor_with(context, sim, probe.node)
    spin_until(executor, lambda: len(probe.odom) == 1 and probe.cmd.get_subscription_count() == 1,
               what="the first state")
    start = odometry_to_robot(probe.odom[0], (0, 4), 0.3, 1.0)
    np.testing.assert_allclose(start[:2], SimConfig().robot_start)
    probe.cmd.publish(velocity_to_twist([0.4, 0.8], start[8]))  # world frame -> body frame
    spin_until(executor, lambda: len(probe.odom) == 2 and len(probe.steps) == 1, what="one step")
    after = odometry_to_robot(probe.odom[1], (0, 4), 0.3, 1.0)
    np.testing.assert_allclose(after[:2], start[:2] + 0.25 * np.array([0.4, 0.8]), atol=1e-12)
    np.testing.assert_allclose(after[2:4], [0.4, 0.8], atol=1e-12)
    assert time_to_ns(probe.odom[1].header.stamp) - time_to_ns(probe.odom[0].header.stamp) == 250_000_000
    step = probe.steps[0]
    assert (step.step, step.case_id, step.outcome, step.time) == (1, 0, "running", 0.25)
    assert step.reward == pytest.approx(0.1 * (8.0 - math.hypot(0.1, 7.8)), abs=1e-12)  # progress only


def test_a_unicycle_simulator_reads_a_speed_and_a_turn_rate(context):
    from rclpy.node import Node

    from msg_adapters import velocity_to_twist

    sim = CrowdSimNode(context=context, parameter_overrides=params(
        lockstep=True, episodes=1, cmd_timeout=5.0, sim="robot_kinematics=unicycle;rotation_constraint=0.7"))
    probe = _SimProbe(Node("sim_probe", context=context))
    executor = executor_with(context, sim, probe.node)
    spin_until(executor, lambda: len(probe.odom) == 1 and probe.cmd.get_subscription_count() == 1,
               what="the first state")
    start = odometry_to_robot(probe.odom[0], (0, 4), 0.3, 1.0)
    command = velocity_to_twist(0.6 * np.array([math.cos(start[8] + 0.5), math.sin(start[8] + 0.5)]), start[8], 0.25)
    command.linear.y = 0.3  # a differential-drive base has no sideways velocity: ignored
    probe.cmd.publish(command)
    spin_until(executor, lambda: len(probe.odom) == 2, what="one step")
    after = odometry_to_robot(probe.odom[1], (0, 4), 0.3, 1.0)
    assert after[8] == pytest.approx(start[8] + 0.5)  # turned by angular.z over the step
    np.testing.assert_allclose(after[2:4], 0.6 * np.array([math.cos(after[8]), math.sin(after[8])]), atol=1e-9)


def test_the_simulator_publishes_what_a_mounted_detector_sees(context):
    from rclpy.node import Node

    from crowd_sim_node import CrowdSim
    from msg_adapters.detections import pose_array_to_points, sensor_to_world

    mount = (0.2, 0.0, 0.3)
    sim = CrowdSimNode(context=context, parameter_overrides=params(
        lockstep=True, episodes=1, publish_detections=True, detection_noise=0.0, detection_miss_rate=0.0,
        sensor_x=mount[0], sensor_y=mount[1], sensor_yaw=mount[2], sensor_frame_id="front_laser"))
    probe = _SimProbe(Node("sim_probe", context=context))
    people = []
    probe.node.create_subscription(T.TOPICS[T.PEOPLE].msg_type, T.PEOPLE, people.append, T.STATE_QOS)
    executor = executor_with(context, sim, probe.node)
    spin_until(executor, lambda: len(probe.odom) >= 1 and people, what="the first state and its detections")
    robot = odometry_to_robot(probe.odom[0], (0, 4), 0.3, 1.0)
    assert people[0].header.frame_id == "front_laser" and people[0].header.stamp == probe.odom[0].header.stamp
    seen = sensor_to_world(pose_array_to_points(people[0]), robot[0:2], robot[8], mount)
    truth = CrowdSim(sim.cfg).reset("test", 0).humans[:, 0:2]
    assert len(seen) == len(truth)
    np.testing.assert_allclose(np.sort(seen, axis=0), np.sort(truth, axis=0), atol=1e-9)  # no noise, no misses
    with pytest.raises(InvalidParameterValueException, match="miss_rate"):
        CrowdSimNode(context=context, parameter_overrides=params(publish_detections=True, detection_miss_rate=1.0))


def test_the_planner_navigates_on_people_tracked_from_a_mounted_detector(context):
    mount = {"sensor_x": 0.2, "sensor_y": 0.05, "sensor_yaw": 0.4}
    sim = CrowdSimNode(context=context, parameter_overrides=params(
        lockstep=True, episodes=2, publish_detections=True, detection_noise=0.05, detection_miss_rate=0.1, **mount))
    planner = PlannerNode(context=context, parameter_overrides=params(
        policy="sg_dqn", lockstep=True, use_sim_time=True, people_input="detections", **mount))
    seen = []
    crowd = planner._crowd
    planner._crowd = lambda robot: seen.append(crowd(robot)) or seen[-1]  # what the policy got, state by state
    executor = executor_with(context, sim, planner)
    assert spin_future(executor, sim.done, timeout_s=60, what="two episodes") == 0
    assert [r.outcome for r in sim.records] == ["success", "success"]
    truth = sim.cfg.human_num
    assert max(len(c) for c in seen) == truth and sum(len(c) > 0 for c in seen) > 0.8 * len(seen)
    assert np.isfinite(np.concatenate(seen)).all() and (np.concatenate(seen)[:, 4] == 0.3).all()
    with pytest.raises(InvalidParameterValueException, match="people_input"):
        PlannerNode(context=context, parameter_overrides=params(policy="orca", people_input="lidar"))


def test_a_shutdown_while_the_simulator_flushes_is_not_an_error():
    """crowd_sim's exit waits for its readers' acknowledgements (flush); a Ctrl-C in that wait shuts the
    context down, and the next wait raised RCLError (a traceback and exit code 1, seen in the suite): now
    flush says it stopped (False) and the exit stays clean."""
    from rclpy.node import Node

    with ros_context() as (context, _):
        sim = CrowdSimNode(context=context, parameter_overrides=params(episodes=1))
        reader = Node("ack_reader", context=context)
        reader.create_subscription(T.TOPICS[T.ODOM].msg_type, T.ODOM, lambda m: None, T.STATE_QOS)
        executor = executor_with(context, sim, reader)
        spin_until(executor, lambda: sim._pub[T.ODOM].get_subscription_count() == 1, what="matching")
        assert sim.flush(timeout_s=0.01) in (True, False)  # a live context: waits, whatever the acks
        context.try_shutdown()
        assert sim.flush(timeout_s=0.01) is False


def test_lockstep_sim_steps_with_zero_velocity_after_cmd_timeout(context):
    from rclpy.node import Node

    sim = CrowdSimNode(context=context, parameter_overrides=params(lockstep=True, episodes=1, cmd_timeout=0.05))
    probe = _SimProbe(Node("sim_probe", context=context))
    executor = executor_with(context, sim, probe.node)
    spin_until(executor, lambda: len(probe.steps) >= 2, what="two steps without commands")
    positions = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in probe.odom]
    assert all(p == positions[0] for p in positions)


@pytest.mark.parametrize("name,value,reason", [
    ("scenario", "crowded", "must be one of"), ("episodes", 0, "must be > 0"),
    ("real_time_factor", -1.0, "must be > 0"), ("phase", "eval", "must be one of"),
])
def test_sim_refuses_bad_parameters(context, name, value, reason):
    with pytest.raises(InvalidParameterValueException, match=reason):
        CrowdSimNode(context=context, parameter_overrides=params(**{name: value}))


def test_planner_refuses_bad_parameters(context):
    with pytest.raises(InvalidParameterValueException, match="must be one of"):
        PlannerNode(context=context, parameter_overrides=params(policy="sarl"))
    with pytest.raises(InvalidParameterValueException, match="must be > 0"):
        PlannerNode(context=context, parameter_overrides=params(policy="orca", state_timeout=0.0))


@pytest.mark.parametrize("node,table", [("crowd_sim", SIM_PARAMS), ("planner", PLANNER_PARAMS),
                                        ("recorder", RECORDER_PARAMS), ("player", PLAYER_PARAMS)])
def test_config_files_hold_the_declared_defaults(node, table):
    values = yaml.safe_load((CONFIG / f"{node}.yaml").read_text())[node]["ros__parameters"]
    assert values == {p.name: p.default for p in table}


@pytest.mark.parametrize("node", ["crowd_sim", "planner", "recorder", "player"])
def test_config_files_are_generated_from_the_settings_classes(node):
    """One schema: the YAML is what `python -m sg_dqn_nav.ros.config_files --write config` writes from the node's
    settings dataclass (defaults, descriptions), so a knob added there and not here fails this test."""
    from sg_dqn_nav.ros.config_files import config_file_text

    assert (CONFIG / f"{node}.yaml").read_text() == config_file_text(node), \
        "config/ is stale: run `python -m sg_dqn_nav.ros.config_files --write config`"


def test_node_parameters_come_from_the_settings_classes():
    from sg_dqn_nav.common.settings import PlannerConfig
    from sg_dqn_nav.ros.planner_node import PlannerNodeSettings
    from sg_dqn_nav.schema import field_docs

    by_name = {p.name: p for p in PLANNER_PARAMS}
    assert by_name["planning_width"].default == PlannerConfig().width  # the planner's default, not restated
    assert by_name["robot_radius"].description == field_docs(PlannerNodeSettings)["robot_radius"]
    assert by_name["threads"].check(2.5) == "must be an int, got 2.5"
    assert by_name["threads"].check(0) == "must be > 0, got 0"
    assert by_name["planning_depth"].check(-2) == "must be >= -1, got -2"
    assert by_name["policy"].check("lm_sarl") is None
    sim = {p.name: p for p in SIM_PARAMS}
    assert "no_such_setting" in sim["sim"].check("no_such_setting=1")
    assert sim["sim"].check("timeout_rule=time_limit;reward.goal_radius=0.2") is None
    assert "is required" in {p.name: p for p in PLAYER_PARAMS}["bag"].check("")


def _moving(t) -> bool:
    return math.hypot(t.linear.x, t.linear.y) > 0.1


def _zero(t) -> bool:
    return t.linear.x == 0.0 and t.linear.y == 0.0


@pytest.mark.parametrize("stale_stamp_ns, cause", [(500_000_000, "repeated"), (250_000_000, "backwards")])
def test_repeated_or_backwards_stamps_are_stale_zero_and_not_fresh(context, stale_stamp_ns, cause):
    planner, probe = _planner(context, state_timeout=30.0), StateProbe(context=context)  # no watchdog zeros
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    moving = probe.next_command(_moving)
    probe.publish_state(ROBOT, HUMANS, 500_000_000)
    spin_future(executor, moving, what="a moving command")
    fresh_at = planner._last_activity
    stop = probe.next_command(_zero)
    probe.publish_state(ROBOT, HUMANS, stale_stamp_ns)  # the robot's clock repeats or jumps back
    spin_future(executor, stop, what=f"a zero command for the {cause} state")
    spin_until(executor, lambda: planner.stale_messages == 2, what="both stale messages refused")
    assert planner._last_activity == fresh_at  # the watchdog does not take them for fresh states
    # the control timer now repeats zero, not the last moving command
    n = len(probe.commands)
    spin_until(executor, lambda: len(probe.commands) >= n + 2, what="two control-timer repeats")
    assert all(_zero(t) for t in probe.commands[n:])
    # a newer state is obeyed again
    again = probe.next_command(_moving)
    probe.publish_state(ROBOT, HUMANS, 750_000_000)
    spin_future(executor, again, what="a moving command for a newer state")


def test_a_lockstep_planner_ignores_the_simulators_resends_without_warning(context):
    """A lockstep simulator publishes a state again after STATE_RESEND_S without an answer (the planner may have
    matched late). The planner ignores the resend quietly, whether it answered the state (no second command) or
    still waits for the goal (answered once, when the goal comes); older stamps are still stale and warned."""
    planner, probe = _planner(context, lockstep=True), StateProbe(context=context)
    executor = executor_with(context, planner, probe)
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    probe.publish_state(ROBOT, HUMANS, 0)  # before the goal: held, not answered
    probe.publish_state(ROBOT, HUMANS, 0)  # the resend
    spin_until(executor, lambda: planner.resent_states == 2, what="both resent messages seen")
    assert planner.stale_messages == 0 and probe.commands == []
    answer = probe.next_command()
    probe.publish_goal(ROBOT[5:7])
    spin_future(executor, answer, what="the answer once the goal is in")
    answer = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    spin_future(executor, answer, what="the answer")
    probe.publish_state(ROBOT, HUMANS, 250_000_000)  # the resend of an answered state
    spin_until(executor, lambda: planner.resent_states == 4, what="both resent messages seen")
    assert planner.stale_messages == 0 and len(probe.commands) == 2
    probe.publish_state(ROBOT, HUMANS, 100_000_000)  # older than the answered state: still stale, warned
    spin_until(executor, lambda: planner.stale_messages == 2, what="the older state refused")
    assert len(probe.commands) == 2
    again = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 500_000_000)
    spin_future(executor, again, what="the answer to the next state")


def test_the_sg_dqn_planner_starts_warm_and_a_crowd_size_change_builds_nothing(context):
    planner, probe = _planner(context, policy="sg_dqn", lockstep=True), StateProbe(context=context)
    traces = planner.policy._plan_world
    assert planner.warm_buckets == [5, 10, 20, 50] and traces.built == (5, 10, 20, 50)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    rng = np.random.default_rng(0)
    for k, n in enumerate((2, 50, 7, 0, 13, 5)):  # the crowd size changes every step
        crowd = np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(-1, 1, (n, 2)), np.full(n, 0.3)])
        answer = probe.next_command()
        probe.publish_state(ROBOT, crowd, (k + 1) * 250_000_000)
        spin_future(executor, answer, what=f"the answer for {n} humans")
    assert traces.built == (5, 10, 20, 50)  # nothing was built after start-up
    assert len(planner.latencies_ms) == 6


def test_the_sg_dqn_planner_publishes_one_attention_weight_per_human(context):
    planner, probe = _planner(context, policy="sg_dqn", lockstep=True), StateProbe(context=context)
    markers = []
    probe.create_subscription(T.TOPICS[T.PLANNER_MARKERS].msg_type, T.PLANNER_MARKERS, markers.append,
                              T.MARKER_QOS)
    executor = executor_with(context, planner, probe)
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner) and planner._attention_pub.get_subscription_count() > 0,
               what="planner, probe and marker subscriber matched")
    answer = probe.next_command()
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    spin_future(executor, answer, what="a command")
    spin_until(executor, lambda: len(markers) >= 1, what="attention markers")
    texts = [m for m in markers[0].markers if m.ns == "attention"]
    assert len(texts) == len(HUMANS)  # one weight per human
    weights = [float(m.text) for m in texts]
    expected = planner.policy.attention(odometry_to_robot(_odom_of(ROBOT), ROBOT[5:7], 0.3, 1.0),
                                        pointcloud_to_humans(_cloud_of(HUMANS))[0])[1:]
    np.testing.assert_allclose(weights, expected, atol=0.006)  # the markers print 2 decimals


def _odom_of(robot):
    from msg_adapters import robot_to_odometry

    return robot_to_odometry(robot, 0)


def _cloud_of(humans):
    from msg_adapters import humans_to_pointcloud

    return humans_to_pointcloud(humans, 0)


def test_the_simulator_settings_are_ros_parameters(context):
    sim = CrowdSimNode(context=context, parameter_overrides=params(
        scenario="complex", sim="timeout_rule=time_limit; reward.goal_radius=0.2;regoal_steps=3"))
    assert (sim.cfg.scenario, sim.cfg.human_num, sim.cfg.timeout_rule, sim.cfg.regoal_steps) == (
        "complex", 10, "time_limit", 3)
    assert sim.cfg.reward.goal_radius == 0.2 and sim.cfg.max_steps == 120
    sim.destroy_node()
    for bad, reason in (("walls=3", "expects KEY=VALUE"), ("timeout_rule=never", "timeout_rule must be one of"),
                        ("regoal_steps=two", "needs an int")):
        with pytest.raises(InvalidParameterValueException, match=reason):
            CrowdSimNode(context=context, parameter_overrides=params(sim=bad))


@pytest.mark.parametrize("period, subscribed", [(0.0, True), (1000.0, True), (0.0, False)])
def test_sim_markers_follow_marker_period_and_are_not_built_for_nobody(context, monkeypatch, period, subscribed):
    """Markers are display only: one per state with marker_period 0, otherwise the first and the last state's
    (the episode's start and end, in every bag) and at most one per period between, and none built while
    nobody subscribes; the states themselves are unaffected."""
    from rclpy.node import Node

    from sg_dqn_nav.ros import sim_node

    built = []
    real = sim_node.crowd_markers
    monkeypatch.setattr(sim_node, "crowd_markers", lambda *a, **k: built.append(1) or real(*a, **k))
    watcher = Node("marker_probe", context=context)
    got = []
    if subscribed:
        watcher.create_subscription(T.TOPICS[T.MARKERS].msg_type, T.MARKERS, got.append, T.MARKER_QOS)
    for name in (T.ODOM, T.HUMANS):  # the simulator starts once the planner and this probe listen
        watcher.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, T.STATE_QOS)
    sim = CrowdSimNode(context=context, parameter_overrides=params(lockstep=True, episodes=1, marker_period=period,
                                                                   wait_for_subscribers=2))
    planner = PlannerNode(context=context, parameter_overrides=params(policy="orca", lockstep=True))
    steps = []
    watcher.create_subscription(T.TOPICS[T.STEP].msg_type, T.STEP, steps.append, T.REPORT_QOS)
    executor = executor_with(context, sim, planner, watcher)
    spin_until(executor, lambda: not subscribed or sim._pub[T.MARKERS].get_subscription_count() == 1,
               what="the marker subscription")
    spin_future(executor, sim.done, timeout_s=60, what="the episode")
    spin_until(executor, lambda: len(steps) == len(sim.records[0].rewards), what="every step report")
    states = len(sim.records[0].rewards) + 1
    if not subscribed:
        assert built == []
    elif period == 0.0:  # every state (the first may precede the marker subscription's match)
        assert states - 1 <= len(built) <= states
        spin_until(executor, lambda: len(got) == len(built), what="every marker array")
    else:  # the first and the terminal state's, stamped at the episode's start and end
        assert len(built) == 2
        spin_until(executor, lambda: len(got) == 2, what="both marker arrays")
        stamps = [m.markers[0].header.stamp.sec * 10**9 + m.markers[0].header.stamp.nanosec for m in got]
        assert stamps == [0, round(sim.records[0].time * 1e9)]
    assert sim.records[0].outcome in ("success", "collision", "timeout") and states > 10


def test_the_planner_decides_in_the_episode_frame_of_its_goal(context, tmp_path):
    """A model with the reference code's world-axes input, on a robot whose goal lies in another direction and
    place: the planner turns the world once when the goal arrives (from the robot's position then), so its command
    is the benchmark scene's command turned with the scene."""
    from sg_dqn_nav.methods import make_learner
    from sg_dqn_nav.training.config import TrainConfig

    sim = SimConfig.for_scenario("simple")
    model = make_learner("sg_dqn", TrainConfig(input_frame="reference"), sim, [5]).save_seed_checkpoint(
        0, tmp_path / "reference.pt", sim, {})
    phi, shift = 2.1, np.array([7.0, -3.0])
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    robot, humans = ROBOT.copy(), HUMANS.copy()
    robot[0:2], robot[5:7], robot[8] = rot @ ROBOT[0:2] + shift, rot @ ROBOT[5:7] + shift, ROBOT[8] + phi
    humans[:, 0:2], humans[:, 2:4] = HUMANS[:, 0:2] @ rot.T + shift, HUMANS[:, 2:4] @ rot.T
    planner = _planner(context, policy="sg_dqn", model=str(model), lockstep=True)
    twist = _one_command(context, planner, robot, humans, 250_000_000)
    bench_robot = odometry_to_robot(_odom_of(ROBOT), ROBOT[5:7], 0.3, 1.0)
    expected = make_policy("sg_dqn", sim, str(model)).predict(bench_robot, pointcloud_to_humans(_cloud_of(HUMANS))[0])
    assert np.linalg.norm(expected) > 0.1
    np.testing.assert_allclose(twist_to_velocity(twist, robot[8]), rot @ expected, atol=1e-5)


def _change(executor, client_node, transition_id: int) -> bool:
    from lifecycle_msgs.srv import ChangeState

    client = client_node.create_client(ChangeState, "/planner/change_state")
    spin_until(executor, client.service_is_ready, what="the lifecycle service")
    request = ChangeState.Request()
    request.transition.id = transition_id
    return spin_future(executor, client.call_async(request), what="a transition").success


def _state(executor, client_node) -> str:
    from lifecycle_msgs.srv import GetState

    client = client_node.create_client(GetState, "/planner/get_state")
    spin_until(executor, client.service_is_ready, what="the lifecycle service")
    return spin_future(executor, client.call_async(GetState.Request()), what="the state").current_state.label


def test_the_planner_follows_its_lifecycle_through_the_services(context):
    from lifecycle_msgs.msg import Transition
    from rclpy.node import Node

    planner = _planner(context, lockstep=True, autostart=False)
    manager, probe = Node("lifecycle_manager", context=context), StateProbe(context=context)
    executor = executor_with(context, planner, manager, probe)
    assert _state(executor, manager) == "unconfigured" and planner.policy is None
    assert _change(executor, manager, Transition.TRANSITION_CONFIGURE)
    assert _state(executor, manager) == "inactive"
    probe.publish_goal(ROBOT[5:7])
    spin_until(executor, lambda: probe.matched_with(planner), what="planner and probe matched")
    probe.publish_state(ROBOT, HUMANS, 250_000_000)
    spin_until(executor, lambda: planner._odom is not None and planner._humans is not None, what="the state")
    assert probe.commands == []  # inactive: no command
    answer = probe.next_command()
    assert _change(executor, manager, Transition.TRANSITION_ACTIVATE)  # the waiting state is answered
    assert math.hypot(*twist_to_velocity(spin_future(executor, answer), math.pi / 2)) > 0.1
    stop = probe.next_command()
    assert _change(executor, manager, Transition.TRANSITION_DEACTIVATE)
    assert math.hypot(*twist_to_velocity(spin_future(executor, stop), math.pi / 2)) == 0.0  # one zero command
    count = len(probe.commands)
    probe.publish_state(ROBOT, HUMANS, 500_000_000)
    spin_until(executor, lambda: planner._odom_ns == 500_000_000, what="the next state")
    assert len(probe.commands) == count  # deactivated: not answered
    assert _change(executor, manager, Transition.TRANSITION_CLEANUP)
    assert _state(executor, manager) == "unconfigured" and planner.policy is None


def test_a_lifecycle_planner_with_a_bad_model_fails_configure_and_stays_unconfigured(context, tmp_path):
    from lifecycle_msgs.msg import Transition
    from rclpy.node import Node

    planner = _planner(context, policy="sg_dqn", model=str(tmp_path / "missing.pt"), autostart=False)
    manager = Node("lifecycle_manager", context=context)
    executor = executor_with(context, planner, manager)
    assert not _change(executor, manager, Transition.TRANSITION_CONFIGURE)
    assert _state(executor, manager) == "unconfigured" and "missing.pt" in planner.policy_error
