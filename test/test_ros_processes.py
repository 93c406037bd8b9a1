"""The colcon-installed executables as separate processes (needs ``scripts/bootstrap.sh`` first).

Each test gets its own ROS_DOMAIN_ID from domain_coordinator; discovery stays on localhost.
"""
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("rclpy")

from msg_adapters import EpisodeReport, StepReport, from_diagnostic_array  # noqa: E402
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.common.checkpoint import shipped_model  # noqa: E402
from sg_dqn_nav.ros.bags import custom_metadata, find_bags, read_bag  # noqa: E402
from sg_dqn_nav.ros.executables import NODE_EXECUTABLES, find_executable, package_prefix  # noqa: E402
from sg_dqn_nav.ros.recorder_node import LATE_BAG  # noqa: E402
from sg_dqn_nav.ros.testing import SpinTimeout, executor_with, ros_context, spin_until  # noqa: E402

pytestmark = pytest.mark.ros


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _interrupt_all(*procs: subprocess.Popen) -> None:
    """SIGINT each process still running (SIGCONT first: it may be stopped), SIGKILL after 15 s."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def _start_collecting(args: list[str], env: dict) -> tuple[subprocess.Popen, list[str]]:
    """A process, and the list its output lines (stdout and stderr) are collected into by a thread."""
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
    return proc, lines


def _start_recorder(output_dir, env: dict, *params: str) -> tuple[subprocess.Popen, list[str]]:
    """The recorder process on sim time (``params``: more ``name:=value``), and its output lines as they come."""
    extra = [arg for param in params for arg in ("-p", param)]
    return _start_collecting([str(find_executable("recorder")), "--ros-args", "-p", f"output_dir:={output_dir}",
                              "-p", "use_sim_time:=true", *extra], env)


def _start_orca_planner(env: dict) -> subprocess.Popen:
    """A lockstep ORCA planner process on sim time (its output discarded)."""
    return subprocess.Popen([str(find_executable("planner")), "--ros-args", "-p", "policy:=orca", "-p",
                             "lockstep:=true", "-p", "use_sim_time:=true"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.mark.parametrize("name", NODE_EXECUTABLES + ("sg-dqn-nav-demo",))
def test_ament_index_rule_finds_every_executable(name):
    path = find_executable(name)
    assert path == package_prefix() / "lib" / "sg_dqn_nav" / name
    assert os.access(path, os.X_OK)


def test_demo_runs_episodes_in_three_processes(tmp_path):
    result = subprocess.run([str(find_executable("sg-dqn-nav-demo")), "--episodes", "2", "--policy", "orca",
                             "--output", str(tmp_path), "--timeout", "90"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "orca on simple, test cases 0..1 (2 bags)" in result.stdout
    bags = find_bags(tmp_path / "bags")
    assert [custom_metadata(b)["case_id"] for b in bags] == ["0", "1"]
    assert all(read_bag(b, trajectory=False).record() for b in bags)  # complete: every step report
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000
    assert (tmp_path / "simple_test_case0000.gif").stat().st_size > 10_000  # the first episode, animated
    for name in ("crowd_sim", "planner", "recorder"):
        assert "Traceback" not in (tmp_path / "logs" / f"{name}.log").read_text()


def test_the_robot_demo_drives_a_unicycle_from_detections_with_stamped_commands(tmp_path):
    """``sg-dqn-nav-demo --robot`` with a (barely trained) unicycle model: the simulator's robot is a unicycle, the
    planner reads the simulated detections through its tracker and sends TwistStamped, the recorder keeps both."""
    from rosbags.highlevel import AnyReader

    from sg_dqn_nav.training.config import TrainConfig
    from sg_dqn_nav.training.train import train

    model = train(TrainConfig(robot_kinematics="unicycle", episodes=2, val_interval=2, val_cases=2, batch_size=8,
                              updates_per_episode=2, parallel_envs=2), tmp_path / "model", progress=False)
    out = tmp_path / "demo"
    result = subprocess.run([str(find_executable("sg-dqn-nav-demo")), "--robot", "--model", str(model), "--episodes",
                             "2", "--output", str(out), "--timeout", "90"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "unicycle robot (+-3.142 rad a step), people from detections, stamped commands" in result.stdout
    assert "social (episode means): min distance" in result.stdout
    # the episodes' bags (under load a command answering a terminal state can come after its bag closed: the
    # recorder keeps it in the late bag, warned)
    bags = [b for b in find_bags(out / "bags") if b.name != LATE_BAG]
    assert [custom_metadata(b)["case_id"] for b in bags] == ["0", "1"]
    with AnyReader([bags[0]]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types["/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
    assert types["/people_detections"] == "geometry_msgs/msg/PoseArray"
    episode = read_bag(bags[0], trajectory=False)
    assert episode.record() and episode.counts["/people_detections"] == episode.counts["/odom"]
    assert (out / "simple_test_case0000.gif").stat().st_size > 10_000
    # a holonomic model is refused by the robot demo in one line, before any node starts
    refused = subprocess.run([str(find_executable("sg-dqn-nav-demo")), "--robot", "--model",
                              str(shipped_model("simple")), "--episodes", "1", "--output", str(tmp_path / "no")],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "cannot be built" in refused.stderr and "Traceback" not in refused.stderr


def test_recorder_closes_its_bag_on_sigterm(tmp_path):
    from rclpy.node import Node

    with ros_context() as (context, domain):
        env = _env(domain)
        recorder = subprocess.Popen([str(find_executable("recorder")), "--ros-args", "-p",
                                     f"output_dir:={tmp_path}", "-p", "use_sim_time:=true"],
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        recorder_lines = []
        reader = threading.Thread(target=lambda: recorder_lines.extend(recorder.stdout), daemon=True)
        reader.start()
        probe = Node("step_probe", context=context)
        for name in (T.ODOM, T.HUMANS):  # the simulator waits for the recorder and this probe
            probe.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, T.STATE_QOS)
        sim = subprocess.Popen([str(find_executable("crowd_sim")), "--ros-args", "-p", "real_time_factor:=20.0",
                                "-p", "wait_for_subscribers:=2", "-p", "episodes:=1"],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            steps = []
            probe.create_subscription(T.TOPICS[T.STEP].msg_type, T.STEP,
                                      lambda m: steps.append(from_diagnostic_array(m, StepReport)), T.REPORT_QOS)
            spin_until(executor_with(context, probe),
                       lambda: len(steps) >= 8 and all(any(f"first message (/{topic}," in line
                                                               for line in recorder_lines)
                                                       for topic in (T.STEP, T.ODOM)),
                       timeout_s=30, what="eight simulator steps, some of them recorded")
            recorder.send_signal(signal.SIGTERM)
            recorder.wait(timeout=15)
            reader.join(timeout=5)
            out = "".join(recorder_lines)
            assert recorder.returncode == 0, out
            assert "Traceback" not in out
            sim.send_signal(signal.SIGINT)
            sim_out, _ = sim.communicate(timeout=15)
            assert sim.returncode == 0, sim_out
        finally:
            for proc in (recorder, sim):
                if proc.poll() is None:
                    proc.kill()
                    proc.communicate()
    [bag] = find_bags(tmp_path)
    ep = read_bag(bag)
    # The episode was still running (a queued step or two drained after the signal may have ended it):
    # every step up to the last recorded one is there, and a finished episode is a complete bag.
    assert len(ep.steps) >= 1 and [s.step for s in ep.steps] == list(range(1, len(ep.steps) + 1))
    assert len(ep.robot_xy) >= len(ep.steps)
    if custom_metadata(bag)["outcome"] != "incomplete":
        assert ep.record().rewards == [s.reward for s in ep.steps]


@pytest.mark.parametrize("exe,params", [("crowd_sim", ["scenario:=crowded"]), ("planner", ["policy:=sarl"]),
                                        ("recorder", ["split_grace:=0.0"]), ("player", ["bag:=x", "rate:=-1.0"])])
def test_nodes_report_bad_parameters_and_exit_2(exe, params):
    import domain_coordinator

    with domain_coordinator.domain_id() as domain:
        args = [a for p in params for a in ("-p", p)]
        result = subprocess.run([str(find_executable(exe)), "--ros-args", *args],
                                capture_output=True, text=True, timeout=90, env=_env(domain))
    assert result.returncode == 2 and "invalid parameter" in result.stderr and "must be" in result.stderr
    assert "Traceback" not in result.stderr


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))


def _pids_with(env_entry: bytes) -> set[int]:
    """Processes whose environment holds ``env_entry`` (e.g. b"ROS_DOMAIN_ID=42")."""
    found = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/environ", "rb") as f:
                    if env_entry in f.read().split(b"\0"):
                        found.add(int(entry))
            except OSError:  # the process ended, or is not ours to read
                pass
    return found


def test_a_killed_demo_leaves_no_node_running(tmp_path):
    """SIGKILL of the demo process (a harness timeout) must not orphan the simulator, planner or recorder."""
    demo = subprocess.Popen([str(find_executable("sg-dqn-nav-demo")), "--episodes", "50", "--policy", "orca",
                             "--output", str(tmp_path), "--timeout", "300"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        first = demo.stdout.readline()  # "demo: ... (ROS_DOMAIN_ID=N); logs in ..."
        domain = first.split("ROS_DOMAIN_ID=")[1].split(")")[0]
        marker = f"ROS_DOMAIN_ID={domain}".encode()
        deadline = time.monotonic() + 60
        while len(_pids_with(marker) - {demo.pid}) < 3:  # the three children are up
            assert time.monotonic() < deadline, "the demo's children did not start"
            time.sleep(0.2)
        children = _pids_with(marker) - {demo.pid}
    finally:
        demo.kill()
        demo.wait(10)
    deadline = time.monotonic() + 30
    while _pids_with(marker) & children:
        assert time.monotonic() < deadline, f"still running after the demo died: {_pids_with(marker) & children}"
        time.sleep(0.2)


_CLOSED_BAGS: dict = {}
"""Closed bags read so far, by path (a closed bag does not change: the kill test polls its folders often)."""


def _episodes_on_disk(folder, open_only: bool = False) -> list:
    """Every episode under ``folder`` (only the open (.partial) bags a kill left, if ``open_only``), by case."""
    from sg_dqn_nav.ros.bags import BadBag, unfinished_bag_folders

    episodes = []
    if folder.is_dir() and any(p.is_dir() for p in folder.iterdir()):
        for path in [] if open_only else find_bags(folder):
            if path not in _CLOSED_BAGS:
                _CLOSED_BAGS[path] = read_bag(path)
            episodes.append(_CLOSED_BAGS[path])
        for path in unfinished_bag_folders(folder):
            try:
                episodes.append(read_bag(path))
            except BadBag:  # caught before its .mcap file was created (it holds nothing), or as it was closed
                assert not path.exists() or not list(path.glob("*.mcap")), path
    return sorted(episodes, key=lambda ep: int(ep.metadata.get("case_id", -1)))


def _whole(ep) -> bool:
    """The episode finished and every step report and state of it is in the bag."""
    if ep.report is None or [s.step for s in ep.steps] != list(range(1, ep.report.steps + 1)):
        return False
    ep.record()  # raises if the step reports disagree with the episode report
    return len(set(ep.stamps_ns)) == ep.report.steps + 1 and len(set(ep.humans_stamps_ns)) == ep.report.steps + 1


def _first_state_ns(recorder_lines: list[str]) -> int | None:
    """The stamp of the first /odom the recorder received, from its log (None before it has one): the episodes
    that begin at or after it are the ones it can hold whole."""
    for line in list(recorder_lines):
        if "first message (/odom, t = " in line:
            return round(float(line.split("t = ")[1].split(" s)")[0]) * 1e9)
    return None


def _whole_since(episodes: list, first_ns: int) -> list:
    """The whole episodes among ``episodes`` that began at or after ``first_ns``."""
    return [ep for ep in episodes if ep.report is not None and ep.report.start_ns >= first_ns and _whole(ep)]


# (wait for this many more whole episodes on disk, then kill after this many seconds; "boundary": while a whole
# finished episode's bag is still open, i.e. before the next episode has begun, where the recorder that wrote a
# bag only once its episode was complete lost the finished episode)
KILLS = [(2, 0.13), (1, "boundary"), (1, 0.0), (2, "boundary"), (1, 0.27)]
BOUNDARY_GRACE_S = 15.0


def test_a_recorder_killed_at_any_moment_loses_no_finished_episode(tmp_path):
    """SIGKILL of the recorder process five times, each in a lockstep run of its own (simulator, ORCA planner and
    recorder started afresh, the recorder in its own folder), at moments after an episode was whole on disk, two
    of them while that episode's bag was still open (the planner frozen with SIGSTOP at the episode boundary,
    the recorder killed only if the bag still was open). In every folder each episode that was whole on disk
    before the kill is whole after it (the in-progress one, cut, reads back up to its last chunk); the episodes
    the recorder saw are a contiguous run of cases; and bag-metrics counts every whole one (the open ones as
    recovered) with the simulator's own reports. (A recorder restarted into a running simulation is another
    case: its bags begin with the publishers' history.)"""
    from rclpy.node import Node

    from sg_dqn_nav.ros.bags import bag_metrics

    with ros_context() as (context, domain):
        env = _env(domain)
        probe = Node("kill_probe", context=context)
        run: dict = {"planner": None, "finished": {}}
        freeze = {"armed": False, "after": 0, "case": None}

        def on_report(msg) -> None:
            report = from_diagnostic_array(msg, EpisodeReport)
            run["finished"][report.case_id] = report
            if freeze["armed"] and report.case_id > freeze["after"]:
                # hold the lockstep run at the next episode's first state: the finished episode's bag stays open
                run["planner"].send_signal(signal.SIGSTOP)
                freeze.update(armed=False, case=report.case_id)

        probe.create_subscription(T.TOPICS[T.EPISODE].msg_type, T.EPISODE, on_report, T.REPORT_QOS)
        for name in (T.ODOM, T.HUMANS):  # the simulator waits for the recorder, the planner and this probe
            probe.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, T.STATE_QOS)
        executor = executor_with(context, probe)
        # (a long grace: under load the recorder took more than the default 5 s to have a frozen episode whole)
        grace = f"split_grace:={BOUNDARY_GRACE_S}"
        kills = []  # (folder, first state's stamp, cases whole on disk before the kill, the run's reports)
        for k, (more, delay) in enumerate(KILLS):
            folder = tmp_path / f"kill{k}"
            run["finished"] = {}
            planner = run["planner"] = _start_orca_planner(env)
            recorder, lines = _start_recorder(folder, env, grace)
            sim = subprocess.Popen([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                    "-p", "wait_for_subscribers:=3", "-p", "episodes:=1000"],
                                   env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                spin_until(executor, lambda got=lines: _first_state_ns(got) is not None, timeout_s=60,
                           what=f"the first state at the recorder of {folder.name}")
                first_ns = _first_state_ns(lines)
                spin_until(executor, lambda f=folder, t=first_ns, n=more: len(_whole_since(
                    _episodes_on_disk(f), t)) >= n, timeout_s=120, what=f"{more} whole episode(s) in {folder.name}")
                caught = None  # the finished episode whose bag is open at a "boundary" kill
                if delay == "boundary":
                    # The planner is frozen as the probe gets an episode report: the simulator waits for the
                    # answer to the next episode's first state, and the recorder keeps the finished episode's bag
                    # open (for a command after that state) until split_grace. Killed once it is whole on disk.
                    for _ in range(10):
                        freeze.update(armed=True, case=None, after=max(
                            [ep.report.case_id for ep in _episodes_on_disk(folder) if ep.report], default=-1))
                        spin_until(executor, lambda: freeze["case"] is not None, timeout_s=60, what="a report")
                        open_whole = lambda f=folder, c=freeze["case"], t=first_ns: c in {  # noqa: E731
                            ep.report.case_id for ep in _whole_since(_episodes_on_disk(f, open_only=True), t)}
                        try:
                            spin_until(executor, open_whole, timeout_s=BOUNDARY_GRACE_S - 2,
                                       what="the finished episode whole in its open bag")
                        except SpinTimeout:  # the recorder lagged past the grace: try the next episode
                            planner.send_signal(signal.SIGCONT)
                            continue
                        recorder.send_signal(signal.SIGSTOP)
                        if open_whole():  # still open with the recorder frozen (CI once saw it closed just then)
                            caught = freeze["case"]
                            break
                        recorder.send_signal(signal.SIGCONT)
                        planner.send_signal(signal.SIGCONT)
                    else:
                        pytest.fail("no finished episode caught whole in its open bag in 10 tries")
                else:
                    time.sleep(delay)
                recorder.send_signal(signal.SIGSTOP)  # what is whole on disk at the kill
                whole = {ep.report.case_id for ep in _whole_since(_episodes_on_disk(folder), first_ns)}
                recorder.kill()
                recorder.wait(timeout=15)
                planner.send_signal(signal.SIGCONT)
                assert sim.poll() is None, "the simulator ran out of episodes before the kill"
                spin_until(executor, lambda w=whole: w <= set(run["finished"]), timeout_s=30,
                           what="the simulator's reports of the episodes whole on disk, at the probe")
            finally:
                _interrupt_all(sim, planner, recorder)
            kills.append((folder, first_ns, whole, dict(run["finished"]), caught))
    for folder, first_ns, whole_before, finished, caught in kills:
        episodes = _episodes_on_disk(folder)
        whole = {ep.report.case_id: ep for ep in _whole_since(episodes, first_ns)}
        assert whole_before and whole_before <= set(whole), (folder, sorted(whole_before), sorted(whole))
        # (an episode in progress whose bag was killed before its first step report was flushed names no case)
        assert all(ep.cut and ep.report is None and not ep.steps for ep in episodes if "case_id" not in ep.metadata)
        seen = sorted(int(ep.metadata["case_id"]) for ep in episodes if "case_id" in ep.metadata)  # one bag a case
        assert seen == list(range(seen[-1] + 1)), (folder, seen)
        assert caught is None or whole[caught].cut, (folder, caught)  # the kill left it open, and it is whole
        groups = bag_metrics(folder)
        assert len(groups) == 1, [(k["policy"], k["scenario"], k["phase"], k["bags"]) for k, _, _ in groups]
        [(key, records, _)] = groups
        counted = {r.case_id: r for r in records}
        for case, ep in whole.items():
            assert counted[case].rewards == [s.reward for s in ep.steps] and ep.report == finished[case]
        assert {path for path, _ in key["recovered"]} >= {str(ep.path) for ep in whole.values() if ep.cut}
    assert sum(caught is not None for *_, caught in kills) == sum(delay == "boundary" for _, delay in KILLS)
    assert len(kills) == len(KILLS)


def test_the_simulator_waits_for_a_lagging_recorder_before_it_exits(tmp_path):
    """The recorder is frozen (SIGSTOP) from its first command through a lockstep run and let go only after the
    simulator has finished: the simulator, still waiting for its readers' acknowledgements, resends what the
    frozen reader missed, and every bag is complete, every state and command in it. (CI, with two trainings on
    the cores, once lost the last 7 states and the report of a demo's last episode: the recorder lagged and the
    simulator had exited 0.5 s after it. Then CI lost two episodes' reports and most states of this test: the
    publishers held 50 states (now RECORD_DEPTH) and the recorder's drain stopped at its timer.)"""
    with ros_context() as (_, domain):
        env = _env(domain)
        # split_grace long: a bag closes when its episode is complete (the claim under test), not because the burst
        # after the freeze took the default 5 s of wall clock to drain (CI once, under load, filed a message into
        # late_messages; what it was is printed below if it happens again)
        recorder, recorder_lines = _start_recorder(tmp_path, env, "split_grace:=30.0")
        planner = _start_orca_planner(env)
        sim, sim_lines = _start_collecting([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                            "-p", "wait_for_subscribers:=2", "-p", "episodes:=3"], env)
        try:
            deadline = time.monotonic() + 60
            # Frozen once it has the first state and the first command: a recorder that has not yet matched the
            # planner when it closes a bag sees no /cmd_vel publisher and does not wait for commands (under load
            # CI froze it before that match: the commands, transient-local, came later, into late_messages).
            while not all(any(f"first message ({topic}," in line for line in recorder_lines)
                          for topic in ("/odom", "/cmd_vel")):
                assert time.monotonic() < deadline and sim.poll() is None, "".join(sim_lines + recorder_lines)
                time.sleep(0.01)
            recorder.send_signal(signal.SIGSTOP)  # from the first step on, it takes nothing
            while not any("finished 3 episode(s)" in line for line in sim_lines):
                assert time.monotonic() < deadline + 60 and sim.poll() is None, "".join(sim_lines)
                time.sleep(0.05)
            time.sleep(1.0)  # longer than the simulator used to wait before it exited
            recorder.send_signal(signal.SIGCONT)
            assert sim.wait(timeout=30) == 0, "".join(sim_lines)
            recorder.send_signal(signal.SIGINT)
            assert recorder.wait(timeout=30) == 0, "".join(recorder_lines)
        finally:
            _interrupt_all(sim, planner, recorder)
    assert any("every subscriber acknowledged" in line for line in sim_lines), "".join(sim_lines)
    late = tmp_path / LATE_BAG
    assert not late.exists(), (read_bag(late, trajectory=False).counts, "".join(recorder_lines))
    bags = find_bags(tmp_path)
    assert [custom_metadata(b)["case_id"] for b in bags] == ["0", "1", "2"], "".join(recorder_lines)
    for bag in bags:
        content = read_bag(bag, trajectory=False)
        assert content.report is not None and len(content.steps) == content.report.steps
        states = content.report.steps + 1  # the start and one per step
        assert content.counts["/odom"] == content.counts["/humans"] == content.counts["/clock"] == states, bag
        assert content.counts.get("/cmd_vel", 0) >= content.report.steps, (bag, content.counts)
