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

from msg_adapters import StepReport, from_diagnostic_array  # noqa: E402
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.ros.bags import custom_metadata, find_bags, read_bag  # noqa: E402
from sg_dqn_nav.ros.executables import NODE_EXECUTABLES, find_executable, package_prefix  # noqa: E402
from sg_dqn_nav.ros.testing import executor_with, ros_context, spin_until  # noqa: E402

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


def _start_recorder(output_dir, env: dict) -> tuple[subprocess.Popen, list[str]]:
    """The recorder process on sim time, and its output lines as they come."""
    return _start_collecting([str(find_executable("recorder")), "--ros-args", "-p", f"output_dir:={output_dir}",
                              "-p", "use_sim_time:=true"], env)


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


def test_a_killed_recorder_loses_at_most_the_episode_in_progress(tmp_path):
    """SIGKILL of the recorder process after its first episode's bag was written, in the middle of the
    second episode: the first bag is complete and readable with rosbags and with the mcap reader; nothing
    of the second is taken for a bag (at most a folder that bag-metrics reports as unfinished)."""
    from mcap.reader import make_reader

    from sg_dqn_nav.ros.bags import bag_metrics

    with ros_context() as (context, domain):
        env = _env(domain)
        recorder, recorder_lines = _start_recorder(tmp_path, env)
        planner = _start_orca_planner(env)
        from rclpy.node import Node

        probe = Node("kill_probe", context=context)
        probe_steps = []
        probe.create_subscription(T.TOPICS[T.STEP].msg_type, T.STEP,
                                  lambda m: probe_steps.append(from_diagnostic_array(m, StepReport)), T.REPORT_QOS)
        for name in (T.ODOM, T.HUMANS):  # the simulator also waits for this probe (3 subscribers)
            probe.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, T.STATE_QOS)
        # Many episodes, so that the simulator is still running when the recorder is killed.
        sim = subprocess.Popen([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                "-p", "wait_for_subscribers:=3", "-p", "episodes:=100"],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            # the first bag is in place and the second episode is under way
            spin_until(executor_with(context, probe),
                       lambda: any("wrote " in line for line in recorder_lines)
                       and any(s.case_id >= 1 and s.step >= 3 for s in probe_steps),
                       timeout_s=60, what="a written bag and the next episode running")
            recorder.kill()
            recorder.wait(timeout=15)
        finally:
            _interrupt_all(sim, planner, recorder)
    bags = find_bags(tmp_path)
    assert [custom_metadata(b)["case_id"] for b in bags][:1] == ["0"]
    first = read_bag(bags[0])
    assert first.record().case_id == 0 and len(first.steps) == first.report.steps  # complete
    mcap_file = next(bags[0].glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == sum(first.counts.values())
    groups = bag_metrics(tmp_path)
    assert groups[0][0]["bags"] == len(bags) and all(b.name.startswith("simple_test_case") for b in bags)
    for _, message in groups[0][0]["skipped_bags"]:
        assert "unfinished bag" in message  # only what a kill mid-write leaves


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


def test_a_recorder_killed_inside_a_bag_write_leaves_every_earlier_bag_whole(tmp_path):
    """A real SIGKILL inside a bag write: the recorder is frozen (SIGSTOP) as soon as a ``.partial`` folder
    appears, and killed only if the folder is still there, i.e. the write is under way (otherwise it is let go
    and the next write is tried). Every bag written before is complete and readable with rosbags and the mcap
    reader; the interrupted one is the ``.partial`` folder, which bag-metrics reports, not a bag."""
    from mcap.reader import make_reader
    from rclpy.node import Node

    from sg_dqn_nav.ros.bags import PARTIAL_SUFFIX, bag_metrics

    def partial_folders() -> list:
        return [p for p in tmp_path.iterdir() if p.name.endswith(PARTIAL_SUFFIX)]

    with ros_context() as (context, domain):
        env = _env(domain)
        recorder, _ = _start_recorder(tmp_path, env)
        planner = _start_orca_planner(env)
        probe = Node("write_kill_probe", context=context)
        for name in (T.ODOM, T.HUMANS):  # the simulator also waits for this probe (3 subscribers)
            probe.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, T.STATE_QOS)
        sim = subprocess.Popen([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                "-p", "wait_for_subscribers:=3", "-p", "episodes:=200"],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        killed_inside = False
        try:
            spin_until(executor_with(context, probe), lambda: any(
                not p.parent.name.endswith(PARTIAL_SUFFIX) for p in tmp_path.glob("*/metadata.yaml")),
                timeout_s=90, what="the first bag")
            deadline = time.monotonic() + 90
            while not killed_inside and time.monotonic() < deadline and sim.poll() is None:
                if not partial_folders():
                    time.sleep(0.0002)  # polling the folder, not waiting for an event to happen
                    continue
                recorder.send_signal(signal.SIGSTOP)
                if partial_folders():  # frozen inside the write
                    recorder.kill()
                    killed_inside = True
                else:  # the write had finished: let it go on to the next episode
                    recorder.send_signal(signal.SIGCONT)
            recorder.wait(timeout=15)
        finally:
            _interrupt_all(sim, planner, recorder)
    assert killed_inside, "no bag write was caught under way"
    bags = find_bags(tmp_path)
    assert bags and len(partial_folders()) == 1
    for bag in bags:  # everything written before the kill is whole
        content = read_bag(bag)
        assert content.report is not None and len(content.steps) == content.report.steps
        with open(next(bag.glob("*.mcap")), "rb") as f:
            assert sum(1 for _ in make_reader(f).iter_messages()) == sum(content.counts.values())
    groups = bag_metrics(tmp_path)
    assert groups[0][0]["bags"] == len(bags)
    assert [message for _, message in groups[0][0]["skipped_bags"]] == [
        f"{partial_folders()[0]}: unfinished bag (the recorder was killed while writing it)"]


def test_the_simulator_waits_for_a_lagging_recorder_before_it_exits(tmp_path):
    """The recorder is frozen (SIGSTOP) through a whole lockstep run and let go only after the simulator has
    finished: the simulator, still waiting for its readers' acknowledgements, resends what the frozen reader
    missed, and every bag is complete, every state and command in it. (CI, with two trainings on the cores,
    once lost the last 7 states and the report of a demo's last episode: the recorder lagged and the simulator
    had exited 0.5 s after it. Then CI lost two episodes' reports and most states of this test: the
    publishers held 50 states (now RECORD_DEPTH) and the recorder's drain stopped at its timer.)"""
    with ros_context() as (_, domain):
        env = _env(domain)
        recorder, recorder_lines = _start_recorder(tmp_path, env)
        planner = _start_orca_planner(env)
        sim, sim_lines = _start_collecting([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                            "-p", "wait_for_subscribers:=2", "-p", "episodes:=3"], env)
        try:
            deadline = time.monotonic() + 60
            # (It may match the planner only later, under load: the commands are transient-local.)
            while not any("first message (/odom," in line for line in recorder_lines):
                assert time.monotonic() < deadline and sim.poll() is None, "".join(sim_lines + recorder_lines)
                time.sleep(0.01)
            recorder.send_signal(signal.SIGSTOP)  # from the first state on, it takes nothing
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
    bags = find_bags(tmp_path)
    assert [custom_metadata(b)["case_id"] for b in bags] == ["0", "1", "2"], "".join(recorder_lines)
    for bag in bags:
        content = read_bag(bag, trajectory=False)
        assert content.report is not None and len(content.steps) == content.report.steps
        states = content.report.steps + 1  # the start and one per step
        assert content.counts["/odom"] == content.counts["/humans"] == content.counts["/clock"] == states, bag
        assert content.counts["/cmd_vel"] >= content.report.steps, bag
