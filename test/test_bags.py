"""The recorder's bags: one per episode, readable by rosbags and by the mcap reader, holding every
step, and giving back the simulator's own metrics exactly (``sg-dqn-nav bag-metrics``)."""
import json
import math
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from crowd_sim_node.config import SimConfig  # noqa: E402
from rclpy.node import Node  # noqa: E402
from crowd_sim_node.metrics import compute_metrics  # noqa: E402
from sg_dqn_nav.ros.sim_node import CrowdSimNode  # noqa: E402
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.cli import main as cli_main  # noqa: E402
from sg_dqn_nav.ros.bags import bag_metrics, custom_metadata, find_bags, read_bag, typestore  # noqa: E402
from sg_dqn_nav.ros.planner_node import PlannerNode  # noqa: E402
from sg_dqn_nav.ros.player_node import PlayerNode  # noqa: E402
from sg_dqn_nav.ros.recorder_node import LATE_BAG, RecorderNode  # noqa: E402
from sg_dqn_nav.ros.testing import (executor_with, matched, params, publisher_of, ros_context,  # noqa: E402
                                    spin_future, spin_until, subscription_of)

pytestmark = pytest.mark.ros
EPISODES = 2


def _nodes(context, out, episodes, recorder_params: dict | None = None, planner_params: dict | None = None, **sim):
    """A lockstep simulator (parameters ``sim``), an ORCA planner and a recorder into ``out``."""
    simulator = CrowdSimNode(context=context, parameter_overrides=params(
        lockstep=True, episodes=episodes, wait_for_subscribers=2, **sim))
    planner = PlannerNode(context=context, parameter_overrides=params(policy="orca", lockstep=True,
                                                                      use_sim_time=True, **(planner_params or {})))
    recorder = RecorderNode(context=context, parameter_overrides=params(output_dir=str(out), use_sim_time=True,
                                                                        **(recorder_params or {})))
    return simulator, planner, recorder


def _recorder_fed_by_hand(context, output_dir, split_grace: float):
    """A recorder on sim time whose messages a test passes to ``_on_message`` itself, and a node that keeps a
    planner's publishers up, as a live run has them: the recorder waits for the commands of a topic that is still
    published, and for the planner's info while a planner publishes one. (Without the info publisher, a feed whose
    /planner/info came after the first episode, as a live run under load gave it, filed it as late.)"""
    recorder = RecorderNode(context=context, parameter_overrides=params(
        output_dir=str(output_dir), use_sim_time=True, split_grace=split_grace))
    planner = Node("a_planner", context=context)
    for name in (T.CMD_VEL, T.PLANNER_INFO):
        planner.create_publisher(T.TOPICS[name].msg_type, name, T.TOPICS[name].qos)
    deadline = time.monotonic() + 10
    while min(recorder.count_publishers(f"/{name}") for name in (T.CMD_VEL, T.PLANNER_INFO)) < 1:
        assert time.monotonic() < deadline, "the recorder never saw the planner's publishers"
        time.sleep(0.01)
    return recorder, planner


def _record(out, episodes, recorder_params: dict | None = None, planner_params: dict | None = None, **sim):
    """``episodes`` lockstep ORCA episodes recorded in-process into ``out``; returns (bags, simulator records)."""
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, out, episodes, recorder_params, planner_params, **sim)
        executor = executor_with(context, simulator, planner, recorder)
        assert spin_future(executor, simulator.done, timeout_s=60, what="the episodes") == 0
        # The last bag is written once the recorder has all of the last episode, or at close.
        spin_until(executor, lambda: recorder.episodes_received == episodes, what="the recorder catching up")
        bags = recorder.close()
        records = simulator.records
        for node in (simulator, planner, recorder):
            node.destroy_node()
    return bags, records


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Two lockstep ORCA episodes recorded in-process; returns (bags folder, bags, simulator records)."""
    out = tmp_path_factory.mktemp("bags")
    return (out, *_record(out, EPISODES))


def test_one_bag_per_episode_with_metadata(run):
    out, bags, records = run
    assert find_bags(out) == sorted(bags) and len(bags) == EPISODES
    for path, record in zip(sorted(bags), records):
        meta = custom_metadata(path)
        assert meta["scenario"] == "simple" and meta["phase"] == "test" and meta["policy"] == "orca"
        assert (int(meta["case_id"]), meta["outcome"]) == (record.case_id, record.outcome)
        assert (path / f"{path.name}.mcap").is_file()


def test_bags_read_back_with_anyreader_and_hold_every_step(run):
    _, bags, records = run
    for path, record in zip(sorted(bags), records):
        ep = read_bag(path)
        assert [s.step for s in ep.steps] == list(range(1, len(record.rewards) + 1))
        assert [s.reward for s in ep.steps] == record.rewards  # exact float64
        assert ep.report.outcome == record.outcome and ep.report.time == record.time
        assert len(ep.robot_xy) == len(record.rewards) + 1 == len(ep.humans)  # start + one state per step
        np.testing.assert_allclose(ep.robot_xy[0], SimConfig().robot_start)
        np.testing.assert_array_equal(ep.goal, SimConfig().robot_goal)
        stamps = np.diff(ep.stamps_ns)
        assert (stamps == 250_000_000).all()
        assert ep.counts["/cmd_vel"] >= len(record.rewards) and ep.counts["/clock"] == len(ep.robot_xy)
        assert set(ep.counts) >= {"/odom", "/humans", "/goal_pose", "/crowd_sim/markers", "/crowd_sim/step",
                                  "/crowd_sim/episode", "/cmd_vel", "/clock"}


def test_bags_read_back_with_the_mcap_reader(run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, bags, records = run
    path = sorted(bags)[0]
    with open(path / f"{path.name}.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        odom = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/odom"])]
        steps = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/crowd_sim/step"])]
        assert any(r.name == "rosbag2" for r in reader.iter_metadata())
    assert len(odom) == len(records[0].rewards) + 1 and len(steps) == len(records[0].rewards)
    assert math.isclose(odom[0].pose.pose.position.y, -4.0)


def test_bag_metrics_equal_the_simulator_metrics(run):
    out, _, records = run
    [(key, bag_records, metrics)] = bag_metrics(out)
    cfg = SimConfig()
    expected = compute_metrics(records, cfg.time_limit, cfg.time_step, v_pref=cfg.robot_v_pref)
    assert key["policy"] == "orca" and key["bags"] == EPISODES
    assert math.isnan(metrics.pop("run_time_ms")) and math.isnan(expected.pop("run_time_ms"))
    # The social metrics from the bags' states (float32 crowds, velocities from positions) as from the simulator's.
    assert metrics.pop("social") == pytest.approx(expected.pop("social"), rel=1e-5, abs=1e-5)
    assert metrics == expected  # exactly: the same floats through the same function
    assert [r.rewards for r in bag_records] == [r.rewards for r in records]


def test_bag_metrics_command(run, capsys):
    out, _, _ = run
    assert cli_main(["bag-metrics", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"orca on simple, test cases 0..{EPISODES - 1} ({EPISODES} bags)" in text
    assert "N/A" in text and "nan" not in text
    assert cli_main(["bag-metrics", str(out / "nothing_here")]) == 2


def test_player_republishes_a_bag_with_clock(run):
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    _, bags, records = run
    path = sorted(bags)[0]
    with ros_context() as (context, _):
        probe = Node("play_probe", context=context)
        odom, clock = [], []
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # rate 0 plays in one burst
        probe.create_subscription(T.TOPICS[T.ODOM].msg_type, "/odom", odom.append, deep)
        probe.create_subscription(T.TOPICS[T.CLOCK].msg_type, "/clock", clock.append, deep)
        player = PlayerNode(context=context, autostart=False, parameter_overrides=params(bag=str(path), rate=0.0))
        executor = executor_with(context, player, probe)
        spin_until(executor, lambda: all(matched(publisher_of(player, t), subscription_of(probe, t))
                                         for t in ("/odom", "/clock")), what="player and probe matched")
        player.start()
        assert spin_future(executor, player.done, what="playback") == 0
        n = len(records[0].rewards) + 1
        spin_until(executor, lambda: len(odom) == n and len(clock) == n, what="every odometry and clock")
        assert [m.header.stamp for m in odom] == [c.clock for c in clock]
        player.destroy_node()
        probe.destroy_node()


def test_recorder_writes_the_open_episode_on_close(tmp_path):
    """Nothing received is lost when recording stops mid-episode (what SIGINT/SIGTERM do)."""
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path, 1)
        executor = executor_with(context, simulator, planner, recorder)
        spin_until(executor, lambda: recorder.steps_received >= 5, what="five recorded steps")
        [path] = recorder.close()
        received = recorder.steps_received
        for node in (simulator, planner, recorder):
            node.destroy_node()
    assert custom_metadata(path)["outcome"] == "incomplete"
    ep = read_bag(path)
    assert ep.report is None and [s.step for s in ep.steps] == list(range(1, received + 1))
    with pytest.raises(ValueError, match="did not finish"):
        ep.record()
    with pytest.raises(ValueError, match="no finished episodes"):
        bag_metrics(tmp_path)


def test_a_bag_waits_for_the_planners_late_info_to_name_its_policy(tmp_path, monkeypatch):
    """The planner's latched /planner/info can reach the recorder after a fast first episode has ended (seen
    under load in CI: bag 0 said policy "unknown"). While a planner publishes info that has not arrived, a
    finished episode's bag waits for it (up to split_grace) instead of being written without the name."""
    real_publish_info = PlannerNode._publish_info
    monkeypatch.setattr(PlannerNode, "_publish_info", lambda self: None)  # the info is "late"
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path, EPISODES, {"split_grace": 60.0})
        executor = executor_with(context, simulator, planner, recorder)
        assert spin_future(executor, simulator.done, timeout_s=60, what="the episodes") == 0
        spin_until(executor, lambda: recorder.episodes_received >= 1, what="all of the first episode")
        for _ in range(20):  # the recorder's timer runs its bag writing meanwhile
            executor.spin_once(timeout_sec=0.02)
        # the first episode is complete but its bag is not closed without its policy (it is still .partial)
        assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".partial")] == []
        real_publish_info(planner)
        spin_until(executor, lambda: (tmp_path / "simple_test_case0000").is_dir(),
                   what="the first bag, once the info is in")
        bags = recorder.close()
        for node in (simulator, planner, recorder):
            node.destroy_node()
    assert len(bags) == EPISODES and [custom_metadata(p)["policy"] for p in sorted(bags)] == ["orca", "orca"]


def test_throttled_markers_do_not_hold_back_or_flag_a_finished_episode(tmp_path, monkeypatch):
    """Markers are a throttled display topic (``marker_period`` wall seconds): a fast episode's last marker
    can be its first state's. The recorder does not wait for markers up to the episode's end, so the last
    episode counts as received once its states and step reports are in, and its bag is written without
    the "never arrived" warning (which used to come, 2 s late, at the end of every recording)."""
    real_publish_state = CrowdSimNode._publish_state
    # a simulator that sends only each episode's first-state markers (as ours did before it sent the last)
    monkeypatch.setattr(CrowdSimNode, "_publish_state", lambda self, terminal=False: real_publish_state(self))
    said = []
    real_say = RecorderNode._say
    monkeypatch.setattr(RecorderNode, "_say", lambda self, line, warn=False: said.append((line, warn))
                        or real_say(self, line, warn))
    bags, records = _record(tmp_path, EPISODES, marker_period=3600.0)
    assert not [line for line, warn in said if warn], said
    assert len(bags) == EPISODES
    for path, record in zip(sorted(bags), records):
        ep = read_bag(path)
        assert len(ep.steps) == len(record.rewards)
        assert ep.counts.get(f"/{T.MARKERS}") == 1  # the first state's only


def test_a_ctrl_c_while_a_finished_episodes_bag_is_closed_loses_nothing(tmp_path, monkeypatch):
    """A KeyboardInterrupt as a finished episode's bag is being closed: the episode stays queued, its folder is
    only a ``.partial`` one, and close() closes it, whole, under its name."""
    from rosbags.rosbag2 import Writer

    real_close, calls = Writer.close, {"n": 0}

    def interrupted_close(self):
        calls["n"] += 1
        if calls["n"] == 1:
            raise KeyboardInterrupt
        return real_close(self)

    monkeypatch.setattr(Writer, "close", interrupted_close)
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path, 1)
        executor = executor_with(context, simulator, planner, recorder)
        with pytest.raises(KeyboardInterrupt):
            spin_future(executor, simulator.done, timeout_s=60, what="the episode")
            spin_until(executor, lambda: False, timeout_s=10, what="the bag close")
        assert [p.name for p in tmp_path.iterdir()] == ["simple_test_case0000.partial"]
        [path] = recorder.close()  # what run_node's exit does after Ctrl-C
        records = simulator.records
        for node in (simulator, planner, recorder):
            node.destroy_node()
    assert path.name == "simple_test_case0000" and sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    assert custom_metadata(path)["outcome"] in ("success", "collision", "timeout")
    assert read_bag(path).record().rewards == records[0].rewards


def test_a_ctrl_c_inside_a_message_write_neither_loses_nor_repeats_a_message(tmp_path, monkeypatch):
    """A KeyboardInterrupt in the middle of writing a batch of an episode's messages: what was written stays,
    the rest stays pending, and close() writes the rest once (every step report exactly once)."""
    from rosbags.rosbag2 import Writer

    real_write, calls = Writer.write, {"n": 0}

    def interrupted_write(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 40:  # part-way through the episode
            raise KeyboardInterrupt
        return real_write(self, *args, **kwargs)

    monkeypatch.setattr(Writer, "write", interrupted_write)
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path, 1)
        executor = executor_with(context, simulator, planner, recorder)
        with pytest.raises(KeyboardInterrupt):
            spin_until(executor, lambda: False, timeout_s=30, what="the interrupted write")
        [path] = recorder.close()
        received = recorder.steps_received
        for node in (simulator, planner, recorder):
            node.destroy_node()
    assert custom_metadata(path)["outcome"] == "incomplete" and calls["n"] > 40
    ep = read_bag(path)
    assert [s.step for s in ep.steps] == list(range(1, received + 1))
    assert ep.stamps_ns == sorted(set(ep.stamps_ns)) and len(ep.stamps_ns) in (received, received + 1)


def test_bag_typestore_knows_every_recorded_type():
    for name in T.RECORDED_TOPICS:
        assert T.TOPICS[name].type_name in typestore().fielddefs


def test_bags_rebuild_the_simulator_transitions(run):
    """Training from bags: the transitions rebuilt from the recorded episodes are the simulator's own."""
    from crowd_sim_node.env import CrowdSim
    from sg_dqn_nav.ros.bag_training import episode_transitions

    out, bags, records = run
    for path, record in zip(sorted(bags), records):
        tr = episode_transitions(path)
        sim = CrowdSim(SimConfig())
        obs = sim.reset("test", record.case_id)
        assert len(tr) == len(record.rewards)
        for k in range(len(tr)):
            assert np.allclose(tr.robot[k], obs.robot, atol=1e-9)
            assert np.allclose(tr.humans[k], obs.humans, atol=1e-5)  # float32 on the wire
            res = sim.step(tr.next_robot[k, 2:4])
            assert tr.reward[k] == pytest.approx(res.reward, abs=1e-6)
            obs = res.observation
        assert bool(tr.done[-1]) == (record.outcome in ("success", "collision"))
        # a reference-input run indexes the executed velocity in the world-fixed action table
        from crowd_sim_node.frames import action_table

        ref = episode_transitions(path, input_frame="reference")
        nearest = np.argmin(((tr.next_robot[:, None, 2:4] - action_table()[None]) ** 2).sum(-1), axis=1)
        np.testing.assert_array_equal(ref.action, nearest)


def test_training_prefilled_from_bags(run, tmp_path):
    from sg_dqn_nav.ros.bag_training import prefill_from_bags
    from sg_dqn_nav.training.train import ReplayMemory, train
    from sg_dqn_nav.training.config import TrainConfig

    out, bags, records = run
    memory = ReplayMemory(1000, 5)
    prefill_from_bags(out, SimConfig(), terminal_transitions=True)(memory)
    assert memory.size == [sum(len(r.rewards) for r in records)]
    cfg = TrainConfig(episodes=2, val_interval=2, val_cases=2, batch_size=16, updates_per_episode=2,
                      parallel_envs=2, replay_capacity=2000)
    best = train(cfg, tmp_path, progress=False, prefill=prefill_from_bags(out, SimConfig(), False))
    assert best.exists()
    world = ReplayMemory(1000, 5, input_frame="reference")  # a reference-input run keeps world states
    prefill_from_bags(out, SimConfig(), terminal_transitions=True)(world)
    assert world.size == memory.size
    np.testing.assert_allclose(world.robot[0, 0, 0:2].numpy(), [0.0, -4.0], atol=1e-6)


def _broken_copies(run, tmp_path):
    """The recorded bags plus a cut one, one with a garbage metadata.yaml, one that is valid YAML of another
    shape, and a folder with a whole .mcap and no metadata.yaml (what a kill between the two leaves)."""
    import shutil

    out, bags, _ = run
    folder = tmp_path / "mixed"
    shutil.copytree(out, folder)
    first = folder / bags[0].name
    broken = {}
    for name in ("cut", "garbage", "other_yaml", "killed"):
        broken[name] = folder / f"zz_{name}"
        shutil.copytree(first, broken[name])
    mcap = next(broken["cut"].glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    (broken["garbage"] / "metadata.yaml").write_text("rosbag2_bagfile_information: [[[\n")
    (broken["other_yaml"] / "metadata.yaml").write_text("hello: world\n")
    (broken["killed"] / "metadata.yaml").unlink()
    return folder, broken


def test_bag_metrics_skips_bad_bags_with_their_reason_and_strict_fails(run, tmp_path, capsys):
    out, _, records = run
    folder, broken = _broken_copies(run, tmp_path)
    groups = bag_metrics(folder)
    key, got, metrics = groups[0]
    assert key["bags"] == EPISODES + 1 and key["skipped"] == 3
    # the good bags still count, exactly, and the episode in the folder without metadata is read from its .mcap
    assert [r.case_id for r in got] == [0, 0, 1] and all(r.rewards == records[r.case_id].rewards for r in got)
    reasons = dict(key["skipped_bags"])
    assert "unreadable bag" in reasons[str(broken["cut"])]
    assert "not valid YAML" in reasons[str(broken["garbage"])]
    assert "not a rosbag2 metadata file" in reasons[str(broken["other_yaml"])]
    assert [path for path, _ in key["recovered"]] == [str(broken["killed"])]
    assert cli_main(["bag-metrics", str(folder)]) == 0
    text = capsys.readouterr().out
    assert "skipped 3 bag(s):" in text and str(broken["cut"]) in text and "recovered 1 bag(s):" in text
    assert cli_main(["bag-metrics", str(folder), "--strict"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert cli_main(["bag-metrics", str(broken["cut"])]) == 2  # nothing readable: a message, exit 2
    assert "unreadable bag" in capsys.readouterr().err


def test_a_recorded_episode_renders_from_its_bag(run, tmp_path):
    from PIL import Image

    from sg_dqn_nav.tools.render import write
    from sg_dqn_nav.ros.figure import frames_from_bag

    _, bags, records = run
    frames = frames_from_bag(bags[0])
    assert frames.outcome == records[0].outcome and len(frames.states) >= len(records[0].rewards)
    out = write(frames, tmp_path / "bag.gif")
    with Image.open(out) as gif:
        assert gif.n_frames == len(frames.states)


def test_commands_are_filed_by_when_they_were_published_not_when_they_arrived(tmp_path, monkeypatch):
    """A recorder that fell behind takes each topic's backlog in turn (in CI the stalled recorder got a whole
    run's states before its commands). /cmd_vel has no header: each command goes to the bag of the state it
    answers, by the DDS source timestamps, and an episode's bag waits until a command published after the next
    episode's first /clock has come. The messages of a live run are fed to a second recorder with every
    command last: its bags hold the same commands, steps + 1 per episode (the terminal state's answer too)."""
    taken = []
    real_on_message = RecorderNode._on_message

    def taking(self, name, resolved, qos, raw, info):  # (rclpy passes the message info to a 2-argument callback)
        taken.append((name, resolved, qos, raw, info))
        real_on_message(self, name, resolved, qos, raw, info)

    monkeypatch.setattr(RecorderNode, "_on_message", taking)
    live_bags, records = _record(tmp_path / "live", EPISODES)
    monkeypatch.setattr(RecorderNode, "_on_message", real_on_message)
    backlog = sorted(taken, key=lambda args: args[0] == T.CMD_VEL)  # stable: every command after the rest
    assert backlog != taken
    with ros_context() as (context, _):
        recorder, planner = _recorder_fed_by_hand(context, tmp_path / "late", 60.0)
        written_before_commands = None
        for args in backlog:
            if args[0] == T.CMD_VEL and written_before_commands is None:
                written_before_commands = len(recorder.bags)
            recorder._on_message(*args)
        late_bags = recorder.close()
        for node in (recorder, planner):
            node.destroy_node()
    assert written_before_commands == 0  # no bag was written before its commands came
    assert len(late_bags) == len(live_bags) == EPISODES
    commands = [[read_bag(bag, trajectory=False).counts[f"/{T.CMD_VEL}"] for bag in sorted(bags)]
                for bags in (late_bags, live_bags)]
    assert commands[0] == commands[1]
    steps = [len(record.rewards) for record in records]
    # _record closes once the last episode is in, maybe before the answer to its terminal state
    assert commands[0][:-1] == [n + 1 for n in steps[:-1]] and commands[0][-1] in (steps[-1], steps[-1] + 1)


def test_without_clock_recorded_commands_are_filed_by_arrival_and_hold_back_no_bag(tmp_path):
    """With /clock left out of ``topics`` there is no publication order to file a command by: commands are
    filed under the node's time at arrival, and a finished episode's bag is written without waiting for a
    command after the next episode's first /clock (it waited the whole split_grace)."""
    topics = [name for name in T.RECORDED_TOPICS if name != T.CLOCK]
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path, EPISODES, {"split_grace": 60.0, "topics": topics})
        executor = executor_with(context, simulator, planner, recorder)
        assert spin_future(executor, simulator.done, timeout_s=60, what="the episodes") == 0
        spin_until(executor, lambda: (tmp_path / "simple_test_case0000").is_dir(), timeout_s=10,
                   what="the first bag, long before split_grace")
        bags = recorder.close()
        for node in (simulator, planner, recorder):
            node.destroy_node()
    counts = [read_bag(bag, trajectory=False).counts for bag in sorted(bags)]
    assert len(bags) == EPISODES and all("/clock" not in c and c["/cmd_vel"] >= c["/odom"] - 1 for c in counts)


def test_a_recorder_that_matches_the_planner_late_still_gets_its_commands_and_a_late_simulator_does_not(tmp_path):
    """Commands are transient-local (CMD_QOS): a recorder that discovers the planner after it has published
    (in CI, under load, 3 s after a whole run) receives them all; the simulator subscribes volatile
    (SIM_CMD_QOS) and never takes an old command for the answer to its state."""
    from geometry_msgs.msg import Twist, Vector3

    with ros_context() as (context, _):
        planner = Node("a_planner", context=context)
        pub = planner.create_publisher(Twist, T.CMD_VEL, T.CMD_QOS)
        for i in range(5):
            pub.publish(Twist(linear=Vector3(x=0.1 * i)))
        old_commands_seen_by_sim = []
        sim_like = Node("a_simulator", context=context)
        sim_like.create_subscription(Twist, T.CMD_VEL, old_commands_seen_by_sim.append, T.SIM_CMD_QOS)
        recorder = RecorderNode(context=context, parameter_overrides=params(output_dir=str(tmp_path)))
        executor = executor_with(context, planner, sim_like, recorder)
        spin_until(executor, lambda: recorder.messages_received == 5 and pub.get_subscription_count() == 2,
                   what="the five earlier commands at the recorder")
        for _ in range(10):
            executor.spin_once(timeout_sec=0.02)
        [bag] = recorder.close()
        for node in (planner, sim_like, recorder):
            node.destroy_node()
    assert old_commands_seen_by_sim == []
    assert read_bag(bag, trajectory=False).counts == {f"/{T.CMD_VEL}": 5}


def test_stamped_commands_drive_the_simulator_and_are_recorded_with_their_stamps(tmp_path):
    stamped = {"enable_stamped_cmd_vel": True}
    bags, records = _record(tmp_path, 1, recorder_params=stamped, planner_params=stamped, **stamped)
    [(_, bag_records, metrics)] = bag_metrics(tmp_path)
    assert [r.rewards for r in bag_records] == [r.rewards for r in records] and metrics["success"] == 1.0
    from rosbags.highlevel import AnyReader

    from sg_dqn_nav.ros.bags import typestore

    with AnyReader([bags[0]], default_typestore=typestore()) as reader:
        commands = [c for c in reader.connections if c.topic == "/cmd_vel"]
        assert [c.msgtype for c in commands] == ["geometry_msgs/msg/TwistStamped"]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp
                  for c, _, raw in reader.messages(connections=commands)]
    # one command per state the simulator stepped on, stamped with that state's time (0, 0.25 s, ...)
    assert [s.sec * 10**9 + s.nanosec for s in stamps][:len(records[0].rewards)] == [
        250_000_000 * k for k in range(len(records[0].rewards))]


def _snapshot_open_bags(recorder_dir, into):
    """Copy the recorder's open (.partial) bag folders as they are on disk now: what a SIGKILL would leave."""
    import shutil

    from sg_dqn_nav.ros.bags import PARTIAL_SUFFIX

    into.mkdir()
    for folder in recorder_dir.glob(f"*{PARTIAL_SUFFIX}"):
        shutil.copytree(folder, into / folder.name)
    return sorted(into.iterdir())


def test_an_open_bag_reads_back_up_to_its_last_chunk_wherever_it_is_cut(tmp_path):
    """Mid-episode, the open bag on disk holds every step but the last one or two (one flushed chunk per
    batch); cut at any byte, it reads back as a prefix of the steps, never as garbage or an error."""
    from sg_dqn_nav.ros.bags import read_cut_bag

    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path / "rec", 1)
        executor = executor_with(context, simulator, planner, recorder)
        spin_until(executor, lambda: recorder.steps_received >= 12, what="twelve recorded steps")
        received = recorder.steps_received
        [snapshot] = _snapshot_open_bags(tmp_path / "rec", tmp_path / "killed")
        recorder.close()
        for node in (simulator, planner, recorder):
            node.destroy_node()
    ep = read_cut_bag(snapshot)
    assert ep.cut and ep.report is None and ep.metadata["outcome"] == "cut" and ep.metadata["case_id"] == "0"
    assert [s.step for s in ep.steps] == list(range(1, len(ep.steps) + 1)) and len(ep.steps) >= received - 2
    assert len(ep.robot_xy) >= len(ep.steps)  # the states up to the last written step, the first one included
    mcap = next(snapshot.glob("*.mcap"))
    data = mcap.read_bytes()
    readable = []
    for cut in range(8, len(data) + 1, max(1, len(data) // 97)):
        mcap.write_bytes(data[:cut])
        steps = [s.step for s in read_cut_bag(snapshot).steps]
        assert steps == list(range(1, len(steps) + 1))
        readable.append(len(steps))
    assert readable == sorted(readable) and readable[0] == 0 and readable[-1] >= received - 3


def test_an_open_bag_keeps_the_metadata_learned_after_it_opened(tmp_path):
    """A bag opened before the planner's info came (a restarted recorder's history bags) is told the policy
    later: killed open, it reads back with it; closed, the file is gone and metadata.yaml holds what close got."""
    from sg_dqn_nav.ros.bags import OPEN_METADATA, PARTIAL_SUFFIX, BagWriter, read_cut_bag

    bag = BagWriter(tmp_path, "simple_test_case0007")
    assert read_cut_bag(bag.partial).metadata["policy"] == "unknown"
    bag.note_metadata({"policy": "sg_dqn"})
    assert bag.partial.name.endswith(PARTIAL_SUFFIX) and read_cut_bag(bag.partial).metadata["policy"] == "sg_dqn"
    path = bag.close({"policy": "sg_dqn", "outcome": "success"})
    assert not (path / OPEN_METADATA).exists() and custom_metadata(path)["policy"] == "sg_dqn"


def test_bag_repair_closes_open_bags_into_ordinary_ones(tmp_path, monkeypatch, capsys):
    """A finished episode whose bag was still open (waiting to be closed) at a kill, and the episode in
    progress: ``bag-metrics`` counts the first and reports the second as cut; ``bag-repair`` turns both into
    ordinary bags (readable by rosbags and the mcap reader) with the same metrics."""
    from mcap.reader import make_reader

    from sg_dqn_nav.ros.bags import OPEN_METADATA, BadBag, read_cut_bag

    monkeypatch.setattr(RecorderNode, "_complete", lambda self, episode: False)  # every bag waits to be closed
    with ros_context() as (context, _):
        simulator, planner, recorder = _nodes(context, tmp_path / "rec", 2, {"split_grace": 600.0})
        executor = executor_with(context, simulator, planner, recorder)
        spin_until(executor, lambda: len(simulator.records) == 1 and recorder.episodes_received == 1
                   and recorder.steps_received >= len(simulator.records[0].rewards) + 5,
                   what="the first episode in and the second running")
        for _ in range(5):
            executor.spin_once(timeout_sec=0.02)
        folders = _snapshot_open_bags(tmp_path / "rec", tmp_path / "killed")
        first_record = simulator.records[0]
        recorder.close()
        for node in (simulator, planner, recorder):
            node.destroy_node()
    assert [f.name for f in folders] == ["simple_test_case0000.partial", "simple_test_case0001.partial"]
    assert read_cut_bag(folders[1]).metadata["policy"] == "orca"
    (folders[1] / OPEN_METADATA).write_text("[1, 2]")  # not the recorder's: named, not taken
    with pytest.raises(BadBag, match="open_metadata.json: not the recorder's metadata"):
        read_cut_bag(folders[1])
    (folders[1] / OPEN_METADATA).write_text(json.dumps({"policy": "orca"}))
    [(key, [record], _)] = bag_metrics(tmp_path / "killed")
    assert record.rewards == first_record.rewards and [p for p, _ in key["recovered"]] == [str(folders[0])]
    [(_, cut_message)] = key["skipped_bags"]
    assert cut_message.startswith(f"{folders[1]}: cut: the recorder was killed during this episode (case 1")
    assert cli_main(["bag-repair", str(tmp_path / "killed")]) == 0
    assert "simple_test_case0000.partial -> " in capsys.readouterr().out
    bags = find_bags(tmp_path / "killed")
    assert [b.name for b in bags] == ["simple_test_case0000", "simple_test_case0001"]
    assert [custom_metadata(b)["outcome"] for b in bags] == [first_record.outcome, "cut"]
    # the planner's latched info is in the first bag only: the second knows its policy from its open folder's
    # metadata (a killed run's recovered bags once said "unknown" and bag-metrics split them off)
    assert [custom_metadata(b)["policy"] for b in bags] == ["orca", "orca"]
    assert all(custom_metadata(b)["repaired"] == "true" for b in bags)
    [(key, [record], _)] = bag_metrics(tmp_path / "killed")
    assert record.rewards == first_record.rewards and not key["recovered"]
    for bag in bags:
        with open(next(bag.glob("*.mcap")), "rb") as f:
            assert sum(1 for _ in make_reader(f).iter_messages()) == sum(read_bag(bag).counts.values())
    assert cli_main(["bag-repair", str(tmp_path / "killed")]) == 0  # idempotent: nothing left to repair
    assert "nothing to repair" in capsys.readouterr().out


@pytest.fixture(scope="module")
def live_messages(tmp_path_factory):
    """The messages a recorder took from a live 4-episode lockstep run, in arrival order, and the records."""
    taken = []
    real_on_message = RecorderNode._on_message

    def taking(self, name, resolved, qos, raw, info):
        taken.append((name, resolved, qos, raw, info))
        real_on_message(self, name, resolved, qos, raw, info)

    RecorderNode._on_message = taking
    try:
        _, records = _record(tmp_path_factory.mktemp("live"), 4)
    finally:
        RecorderNode._on_message = real_on_message
    return taken, records


@pytest.mark.parametrize("order", ["reports_first", "steps_first", "states_first", "info_late", "shuffled_0",
                                   "shuffled_1",
                                   "shuffled_2", "late_joiner_0", "late_joiner_1", "late_joiner_2",
                                   "late_joiner_3", "lossy_0", "lossy_1", "lossy_2"])
@pytest.mark.parametrize("split_grace", [60.0, 1e-9])
def test_every_message_goes_into_its_episodes_bag_whatever_the_topics_order(live_messages, tmp_path, order,
                                                                             split_grace):
    """The recorder is fed a live run's messages with the topics interleaved in another order (each topic's own
    order kept, as DDS delivers them), or as a late joiner gets them (the transient-local history of reports
    first, the states from some step of the second episode on). Every bag holds one episode: one report, its
    own steps and states, each exactly once; every episode that was received whole is a whole bag."""
    import random

    taken, records = live_messages
    by_topic: dict[str, list] = {}
    for args in taken:
        by_topic.setdefault(args[0], []).append(args)
    rng = random.Random(order)
    if order.startswith("late_joiner"):
        stamps = sorted({m[4]["source_timestamp"] for m in by_topic[T.ODOM]})
        # states from a third (or two thirds) of the run on; reports from the start
        join = stamps[len(by_topic[T.ODOM]) * (1 + int(order[-1]) % 2) // 3]
        kept = {name: [m for m in msgs if name in (T.STEP, T.EPISODE, T.PLANNER_INFO, T.CMD_VEL)
                       or m[4]["source_timestamp"] >= join] for name, msgs in by_topic.items()}
        first_steps = len(records[0].rewards)
        drop = rng.randrange(first_steps + 1, first_steps + len(records[1].rewards))  # from inside episode 2
        kept[T.STEP] = kept[T.STEP][drop:]
        by_topic = kept
    if order.startswith("lossy"):
        # a recorder whose reader queue overflowed: every step report of episode 2 lost and most of the others,
        # terminal ones included; the episode reports come last (the state topics kept)
        ends = np.cumsum([len(r.rewards) for r in records])
        by_topic[T.STEP] = [m for i, m in enumerate(by_topic[T.STEP])
                            if not ends[1] <= i < ends[2] and rng.random() < 0.2]
    feed = []
    if order == "info_late":  # the planner's latched info a few steps into the second episode (a live run under load)
        info = by_topic[T.PLANNER_INFO]
        rest = [args for args in taken if args[0] != T.PLANNER_INFO]
        first_report = next(i for i, args in enumerate(rest) if args[0] == T.EPISODE)
        later = [i for i, args in enumerate(rest) if args[0] == T.STEP and i > first_report][3]
        feed = rest[:later + 1] + info + rest[later + 1:]
    elif order in ("reports_first", "steps_first", "states_first", "late_joiner_0"):
        first = {"reports_first": [T.EPISODE], "steps_first": [T.STEP], "states_first": [T.ODOM, T.HUMANS],
                 "late_joiner_0": [T.EPISODE, T.STEP]}[order]
        for name in first:
            feed += by_topic[name]
        kept = {id(a) for msgs in by_topic.values() for a in msgs}
        feed += [args for args in taken if args[0] not in first and id(args) in kept]
    else:  # runs of 1 to 60 messages of one topic at a time (lossy: the episode reports after them all)
        last = by_topic[T.EPISODE] if order.startswith("lossy") else []
        queues = {name: list(msgs) for name, msgs in by_topic.items() if not (last and name == T.EPISODE)}
        while queues:
            name = rng.choice(sorted(queues))
            n = rng.randint(1, 60)
            feed += queues[name][:n]
            del queues[name][:n]
            if not queues[name]:
                del queues[name]
        feed += last
    assert sorted(id(a) for a in feed) == sorted(id(a) for msgs in by_topic.values() for a in msgs)
    with ros_context() as (context, _):
        recorder, planner = _recorder_fed_by_hand(context, tmp_path, split_grace)
        for args in feed:
            recorder._on_message(*args)
        bags = recorder.close()
        for node in (recorder, planner):
            node.destroy_node()
    steps_by_case = {}
    for bag in bags:
        ep = read_bag(bag)
        if bag.name.startswith(LATE_BAG):  # after split_grace: what came later than its episode's close
            assert split_grace < 1 and custom_metadata(bag)["outcome"] == "late"
            continue
        cases = {s.case_id for s in ep.steps} | ({ep.report.case_id} if ep.report else set())
        assert len(cases) <= 1, (bag.name, cases)
        if ep.report is not None:  # no state of another episode in it
            assert all(ep.report.start_ns <= t <= ep.report.end_ns for t in ep.stamps_ns), bag.name
        assert len({s.step for s in ep.steps}) == len(ep.steps)  # none twice
        for s in ep.steps:
            steps_by_case.setdefault(s.case_id, []).append(s.step)
        if ep.report is not None and ep.report.steps == len(ep.steps) and ep.stamps_ns \
                and ep.stamps_ns[0] == ep.report.start_ns:
            assert ep.record().rewards == records[ep.report.case_id].rewards
    for case, steps in steps_by_case.items():
        assert sorted(steps) == sorted(set(steps)), case  # no step in two bags
    if not order.startswith(("late_joiner", "lossy")) and split_grace > 1:
        assert sorted(steps_by_case) == [0, 1, 2, 3]
        assert [read_bag(b).record().rewards for b in sorted(bags)] == [r.rewards for r in records]


def test_the_demo_report_draws_the_episodes_bags_not_a_skipped_one_that_sorts_first(run, tmp_path, capsys):
    """A late_messages bag (commands that came after their episode's bag closed) sorts before the episodes' bags;
    the demo's report took the first bag for its GIF and failed on it with a traceback (seen under load)."""
    import argparse
    import shutil

    from sg_dqn_nav.ros.bringup import _report

    out, bags, _ = run
    folder = tmp_path / "bags"
    shutil.copytree(out, folder)
    late = folder / LATE_BAG  # a bag with no episode in it: bag_metrics skips it
    shutil.copytree(folder / bags[0].name, late)
    mcap = next(late.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    assert find_bags(folder)[0] == late
    code = _report(argparse.Namespace(compare_evaluate=False, episodes=EPISODES), tmp_path, folder, 1.0, False)
    assert code == 0
    text = capsys.readouterr().out
    assert f"animation of the first episode: {tmp_path / sorted(bags)[0].name}.gif" in text
    assert (tmp_path / f"{sorted(bags)[0].name}.gif").is_file() and "skipped 1 bag(s)" in text
