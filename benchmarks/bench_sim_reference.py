"""Our simulator against the SG-DQN reference simulator: single-episode env-steps per second, side by side.

    . scripts/env.sh && python benchmarks/bench_sim_reference.py [--reference-dir PATH] [--seconds 1] [--rounds 5]

Measures, in one process on one thread, our ``crowd_sim_node.env.CrowdSim`` and the authors'
``crowd_sim.envs.crowd_sim.CrowdSim`` (nubot-nudt/SG-DQN) on the paper's two scenarios, interleaved:
every round measures both simulators on every scenario (the order alternates between rounds) and the
table gives the medians over the rounds. Both simulators get the same random robot velocities (uniform in
the unit disc, seeded) and, when an episode ends, are reset to their next train case; the reset cost is
included, as in ``bench_sim.py``.

The reference code is not part of this project and is never copied into it. Get a checkout with

    git clone https://github.com/nubot-nudt/SG-DQN && git -C SG-DQN checkout 29957a2

(29957a2 is the version the paper describes; HEAD is later work in progress whose env step differs only in
its reward arithmetic) and pass ``--reference-dir SG-DQN``. Without ``--reference-dir`` the script extracts
``--reference-commit`` (default 29957a2) from the local read-only mirror ``REFERENCE_MIRROR`` into a
temporary folder, if that mirror exists, and says so.

The reference is configured as its own ``crowd_nav/configs/icra_benchmark/config.py`` says (0.25 s step,
30 s limit, circle_crossing, 5 humans, non-stop humans, centralized ORCA, invisible holonomic robot, the
'coordinates' sensor, so every step computes the robot's observation as in training); 'complex' is the
same with ``sim.human_num = 10`` (the code gives humans 5..9 square-crossing starts). The robot gets a
stand-in policy (its ``act`` is bypassed: the env is driven with ``env.step(ActionXY(vx, vy))``) carrying
the attributes the env reads, including the bookkeeping hooks (``action_values``, ``get_attention_weights``,
``traj``) that the trained TreeSearchRL policy has, so the env does the same per-step list appends.

The reference imports modules this project does not have; stand-ins are put into ``sys.modules`` before it
is imported: ``gym`` (``Env``, ``spaces.Box``, ``envs.registration.register``: used only at import and
construction), ``socialforce`` (empty: only the unused social-force policy needs it), ``matplotlib`` (only
if missing: only ``render`` uses it) and ``rvo2``: a real Python-RVO2 if one is installed, otherwise an
adapter giving Python-RVO2's camelCase API over ``pyrvo`` (the RVO2 C++ library, which our simulator uses
too). The adapter aliases the pass-through methods (no extra Python frame) and wraps the getters in a Python
method (pyrvo returns a Vector2, Python-RVO2 a tuple). The script measures that adapter's per-call cost
against direct pyrvo calls, counts the adapter calls per reference step, and prints the reference rate both
raw and with that measured overhead subtracted (an estimate).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import importlib  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import types  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from crowd_sim_node.config import SimConfig  # noqa: E402
from crowd_sim_node.env import CrowdSim  # noqa: E402

PHASE = "train"
REFERENCE_MIRROR = Path("/work/.mirror/nubot-nudt+SG-DQN/repo")
REFERENCE_COMMIT = "29957a2"
REFERENCE_HUMANS = {"simple": 5, "complex": 10}
CHECK_EVERY = 16  # steps between two looks at the clock


# ----------------------------------------------------------------------------------------------------------
# Stand-ins for the reference's imports


def _gym_stub() -> dict[str, types.ModuleType]:
    """The few names of the old gym API the reference touches (import and construction only)."""
    gym = types.ModuleType("gym")
    spaces = types.ModuleType("gym.spaces")
    envs = types.ModuleType("gym.envs")
    registration = types.ModuleType("gym.envs.registration")

    class Env:
        metadata: dict = {}

    class Box:
        def __init__(self, low, high, shape=None, dtype=np.float32):
            self.low = np.asarray(low, dtype=dtype)
            self.high = np.asarray(high, dtype=dtype)
            self.shape = self.low.shape if shape is None else tuple(shape)
            self.dtype = dtype

    registration.register = lambda *args, **kwargs: None
    gym.Env, spaces.Box = Env, Box
    gym.spaces, gym.envs, envs.registration = spaces, envs, registration
    return {"gym": gym, "gym.spaces": spaces, "gym.envs": envs, "gym.envs.registration": registration}


def _matplotlib_stub() -> dict[str, types.ModuleType]:
    mpl = types.ModuleType("matplotlib")
    lines = types.ModuleType("matplotlib.lines")
    patches = types.ModuleType("matplotlib.patches")
    mpl.lines, mpl.patches = lines, patches
    return {"matplotlib": mpl, "matplotlib.lines": lines, "matplotlib.patches": patches}


def _rvo2_adapter() -> types.ModuleType:
    """Python-RVO2's ``rvo2.PyRVOSimulator`` over pyrvo: aliases where the calls match, Python getters."""
    import pyrvo

    base = pyrvo.RVOSimulator

    class PyRVOSimulator(base):
        """Constructor (timeStep, neighborDist, maxNeighbors, timeHorizon, timeHorizonObst, radius, maxSpeed)."""

        addAgent = base.add_agent
        doStep = base.do_step
        getNumAgents = base.get_num_agents
        setAgentPosition = base.set_agent_position
        setAgentVelocity = base.set_agent_velocity
        setAgentPrefVelocity = base.set_agent_pref_velocity
        setAgentRadius = base.set_agent_radius
        setAgentMaxSpeed = base.set_agent_max_speed
        setAgentNeighborDist = base.set_agent_neighbor_dist
        setAgentMaxNeighbors = base.set_agent_max_neighbors
        setAgentTimeHorizon = base.set_agent_time_horizon
        setAgentTimeHorizonObst = base.set_agent_time_horizon_obst
        getAgentRadius = base.get_agent_radius
        getAgentMaxSpeed = base.get_agent_max_speed
        getGlobalTime = base.get_global_time
        getTimeStep = base.get_time_step
        setTimeStep = base.set_time_step

        def getAgentVelocity(self, i):
            return self.get_agent_velocity(i).to_tuple()

        def getAgentPosition(self, i):
            return self.get_agent_position(i).to_tuple()

        def getAgentPrefVelocity(self, i):
            return self.get_agent_pref_velocity(i).to_tuple()

    module = types.ModuleType("rvo2")
    module.PyRVOSimulator = PyRVOSimulator
    module.__doc__ = "benchmark adapter: Python-RVO2 API over pyrvo"
    return module


def install_shims() -> dict[str, str]:
    """Put the stand-ins into ``sys.modules``; returns what each missing module became."""
    used = {}
    sys.modules.update(_gym_stub())
    used["gym"] = "stub (Env, spaces.Box, envs.registration.register)"
    sys.modules["socialforce"] = types.ModuleType("socialforce")
    used["socialforce"] = "empty stub (only the unused SocialForce policy imports it)"
    try:
        importlib.import_module("matplotlib.lines")
        importlib.import_module("matplotlib.patches")
        used["matplotlib"] = "real (imported, only render() uses it)"
    except ImportError:
        sys.modules.update(_matplotlib_stub())
        used["matplotlib"] = "empty stub (only render() uses it)"
    try:
        real = importlib.import_module("rvo2")
        if not hasattr(real, "PyRVOSimulator"):
            raise ImportError("an rvo2 module without PyRVOSimulator")
        used["rvo2"] = f"real Python-RVO2 ({getattr(real, '__file__', '?')}): no adapter"
    except ImportError:
        sys.modules["rvo2"] = _rvo2_adapter()
        used["rvo2"] = f"adapter over pyrvo {_version('pyrvo')} (RVO2 C++): aliases + Python getters"
    return used


def _version(dist: str) -> str:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # only for the label
        return "?"


# ----------------------------------------------------------------------------------------------------------
# The reference code


def reference_source(reference_dir: Path | None, commit: str, tmp: Path) -> tuple[Path, str]:
    """(folder holding crowd_sim/ and crowd_nav/, a line saying where it came from)."""
    if reference_dir is not None:
        reference_dir = reference_dir.resolve()
        if not (reference_dir / "crowd_sim" / "envs" / "crowd_sim.py").is_file():
            raise SystemExit(f"{reference_dir} is not a checkout of nubot-nudt/SG-DQN (no crowd_sim/envs/crowd_sim.py)")
        head = subprocess.run(["git", "-C", str(reference_dir), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True)
        rev = head.stdout.strip() if head.returncode == 0 else "unknown commit"
        return reference_dir, f"{reference_dir} (--reference-dir, {rev})"
    if not REFERENCE_MIRROR.is_dir():
        raise SystemExit("no --reference-dir and no local mirror: git clone https://github.com/nubot-nudt/SG-DQN "
                         "and pass --reference-dir SG-DQN")
    git = ["git", "--git-dir", str(REFERENCE_MIRROR)]
    rev = subprocess.run(git + ["rev-parse", "--short", f"{commit}^{{commit}}"], capture_output=True, text=True)
    if rev.returncode != 0:
        raise SystemExit(f"commit {commit} not in {REFERENCE_MIRROR}: {rev.stderr.strip()}")
    archive = tmp / "ref.tar"
    with archive.open("wb") as out:
        subprocess.run(git + ["archive", commit, "crowd_sim", "crowd_nav"], stdout=out, check=True)
    with tarfile.open(archive) as tar:
        try:
            tar.extractall(tmp / "SG-DQN", filter="data")
        except TypeError:  # Python < 3.11.4: no extraction filters (our own git archive, trusted)
            tar.extractall(tmp / "SG-DQN")
    return tmp / "SG-DQN", f"nubot-nudt/SG-DQN@{rev.stdout.strip()} extracted from the mirror {REFERENCE_MIRROR}"


class ReferenceRobotPolicy:
    """Stands in for the robot's trained policy: act() is bypassed, so only what reset/step read is here."""

    name = "benchmark-stand-in"
    trainable = False
    multiagent_training = True  # reset() takes the full human count only for multi-agent policies
    kinematics = "holonomic"

    def __init__(self):
        self.time_step = None
        self.action_values = None  # TreeSearchRL has these: step() appends them each step, as in training
        self.traj = None

    def set_time_step(self, time_step):
        self.time_step = time_step

    def get_attention_weights(self):
        return None

    def get_traj(self):
        return self.traj


def reference_config(scenario: str):
    """The icra_benchmark BaseEnvConfig as a private copy (its sections are shared class attributes)."""
    from crowd_nav.configs.icra_benchmark.config import BaseEnvConfig

    config = types.SimpleNamespace()
    for section in ("env", "reward", "sim", "humans", "robot"):
        setattr(config, section, types.SimpleNamespace(**vars(getattr(BaseEnvConfig, section))))
    config.sim.human_num = REFERENCE_HUMANS[scenario]
    return config


def make_reference_env(scenario: str):
    """The reference CrowdSim set up as train.py does, with the stand-in robot policy."""
    from crowd_sim.envs.crowd_sim import CrowdSim as RefCrowdSim
    from crowd_sim.envs.utils.robot import Robot

    config = reference_config(scenario)
    env = RefCrowdSim()
    env.configure(config)
    robot = Robot(config, "robot")
    robot.time_step = env.time_step
    robot.set_policy(ReferenceRobotPolicy())
    env.set_robot(robot)
    return env


# ----------------------------------------------------------------------------------------------------------
# Runners


def action_pool(n: int = 1024, seed: int = 0) -> np.ndarray:
    """(n, 2) random velocities, uniform in the disc of radius v_pref = 1 m/s."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, n)
    speed = np.sqrt(rng.random(n))
    return np.stack([speed * np.cos(angle), speed * np.sin(angle)], -1)


class OursRunner:
    """Our CrowdSim; keeps its episode going between measurements."""

    def __init__(self, cfg: SimConfig, pool: np.ndarray):
        self.sim = CrowdSim(cfg)
        self.actions = [row.copy() for row in pool]
        self.case = 0
        self.k = 0  # index of the next action
        self.sim.reset(PHASE, self.case)

    def run(self, seconds: float) -> tuple[float, int]:
        """(env-steps/s, episodes finished)."""
        sim, actions, n = self.sim, self.actions, len(self.actions)
        steps = episodes = 0
        t0 = time.perf_counter()
        deadline = t0 + seconds
        while True:
            for _ in range(CHECK_EVERY):
                done = sim.step(actions[self.k % n]).done
                self.k += 1
                if done:
                    self.case += 1
                    episodes += 1
                    sim.reset(PHASE, self.case)
            steps += CHECK_EVERY
            now = time.perf_counter()
            if now >= deadline:
                return steps / (now - t0), episodes


class ReferenceRunner:
    """The reference CrowdSim driven with ``env.step(ActionXY(vx, vy))``; ``env.reset('train')`` on done
    walks its train cases 0, 1, 2, ..."""

    def __init__(self, scenario: str, pool: np.ndarray):
        from crowd_sim.envs.utils.action import ActionXY

        self.env = make_reference_env(scenario)
        self.actions = [ActionXY(float(vx), float(vy)) for vx, vy in pool]
        self.k = 0
        self.env.reset(PHASE, 0)

    def run(self, seconds: float) -> tuple[float, int]:
        env, actions, n = self.env, self.actions, len(self.actions)
        steps = episodes = 0
        t0 = time.perf_counter()
        deadline = t0 + seconds
        while True:
            for _ in range(CHECK_EVERY):
                done = env.step(actions[self.k % n])[2]
                self.k += 1
                if done:
                    episodes += 1
                    env.reset(PHASE)
            steps += CHECK_EVERY
            now = time.perf_counter()
            if now >= deadline:
                return steps / (now - t0), episodes


# ----------------------------------------------------------------------------------------------------------
# The adapter's own cost


def adapter_calls_per_step(scenario: str, pool: np.ndarray, steps: int = 400) -> dict[str, float]:
    """rvo2 calls per reference env step (resets included), counted on a fresh env, after its first step
    (which builds the RVO2 simulator once for the run)."""
    rvo2 = sys.modules["rvo2"]
    adapter = rvo2.PyRVOSimulator
    counts: Counter = Counter()

    def counting(name):
        fn = getattr(adapter, name)

        def wrapper(self, *args):
            counts[name] += 1
            return fn(self, *args)

        return wrapper

    names = [name for name in dir(adapter) if name[:1].islower() and name[:1] != "_" and "_" not in name]
    rvo2.PyRVOSimulator = type("CountingPyRVOSimulator", (adapter,), {name: counting(name) for name in names})
    try:
        runner = ReferenceRunner(scenario, pool)
        runner.env.step(runner.actions[0])
        counts.clear()
        for k in range(1, steps + 1):
            if runner.env.step(runner.actions[k % len(runner.actions)])[2]:
                runner.env.reset(PHASE)
    finally:
        rvo2.PyRVOSimulator = adapter
    return {name: c / steps for name, c in sorted(counts.items())}


def adapter_overhead(n_agents: int, calls: int = 20000, repeats: int = 5) -> dict[str, tuple[float, float]]:
    """Per method the reference calls each step: (adapter s/call, direct pyrvo s/call), best of ``repeats``."""
    import pyrvo

    adapter_cls = sys.modules["rvo2"].PyRVOSimulator
    params = (10.0, 10, 5.0, 5.0)
    sims = []
    for cls, add in ((adapter_cls, "addAgent"), (pyrvo.RVOSimulator, "add_agent")):
        sim = cls(0.25, *params, 0.3, 1.0)
        for i in range(n_agents):
            angle = 2 * np.pi * i / max(n_agents, 1)
            getattr(sim, add)((4 * np.cos(angle), 4 * np.sin(angle)), *params, 0.31, 1.0, (0.0, 0.0))
        sims.append(sim)
    a, d = sims
    last = n_agents - 1
    pos, vel = (0.5, -0.25), (0.1, 0.2)
    # (name, adapter call, direct call, number of calls)
    cases = [
        ("setAgentPosition", lambda: a.setAgentPosition(last, pos), lambda: d.set_agent_position(last, pos), calls),
        ("setAgentVelocity", lambda: a.setAgentVelocity(last, vel), lambda: d.set_agent_velocity(last, vel), calls),
        ("setAgentPrefVelocity", lambda: a.setAgentPrefVelocity(last, vel),
         lambda: d.set_agent_pref_velocity(last, vel), calls),
        ("getAgentVelocity", lambda: a.getAgentVelocity(last), lambda: d.get_agent_velocity(last), calls),
        ("getNumAgents", lambda: a.getNumAgents(), lambda: d.get_num_agents(), calls),
        ("doStep", lambda: a.doStep(), lambda: d.do_step(), max(calls // 20, 200)),
    ]
    out = {}
    for name, via_adapter, direct, n in cases:
        best = [float("inf"), float("inf")]
        for _ in range(repeats):
            for j, fn in enumerate((via_adapter, direct)):
                t0 = time.perf_counter()
                for _ in range(n):
                    fn()
                best[j] = min(best[j], (time.perf_counter() - t0) / n)
        out[name] = (best[0], best[1])
    return out


# ----------------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference-dir", type=Path, default=None,
                        help="a checkout of https://github.com/nubot-nudt/SG-DQN (default: extract "
                             f"--reference-commit from {REFERENCE_MIRROR} if it exists)")
    parser.add_argument("--reference-commit", default=REFERENCE_COMMIT,
                        help=f"commit to extract from the mirror (default {REFERENCE_COMMIT}, the paper's version)")
    parser.add_argument("--seconds", type=float, default=1.0, help="seconds per measurement (default 1)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the table gives medians (default 5)")
    parser.add_argument("--scenario", nargs="+", default=["simple", "complex"], choices=["simple", "complex"])
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.rounds < 1:
        parser.error("--seconds must be > 0 and --rounds >= 1")

    import torch  # the reference imports it; one thread like everything else here

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="sg_dqn_reference_") as tmp:
        ref_dir, origin = reference_source(args.reference_dir, args.reference_commit, Path(tmp))
        shims = install_shims()
        sys.path.insert(0, str(ref_dir))
        importlib.import_module("crowd_sim.envs.crowd_sim")  # now, so a failing import is reported before timing
        return _bench(args, origin, shims)


def _bench(args, origin: str, shims: dict[str, str]) -> int:
    import crowd_sim

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"machine: {platform.platform()} | {platform.processor() or platform.machine()} | "
          f"cpu_count {os.cpu_count()} (usable {affinity}) | python {platform.python_version()} | "
          f"numpy {np.__version__} | one process, 1 BLAS/OMP/torch thread | {args.seconds:g} s per measurement, "
          f"{args.rounds} interleaved rounds, medians")
    print(f"reference: {origin}; imported from {Path(crowd_sim.__file__).parent}")
    for module, what in shims.items():
        print(f"  shim {module}: {what}")
    adapter_used = shims["rvo2"].startswith("adapter")
    if adapter_used:
        print("  note: the rvo2 adapter adds a Python layer to the reference's RVO2 calls (the getters are Python "
              "methods; the other methods are aliases); its measured cost is below and is subtracted in the "
              "'est.' column")

    pool = action_pool()
    runners = {}
    for scenario in args.scenario:
        cfg = SimConfig.for_scenario(scenario)
        if cfg.human_num != REFERENCE_HUMANS[scenario]:
            raise SystemExit(f"{scenario}: ours has {cfg.human_num} humans, the reference {REFERENCE_HUMANS[scenario]}")
        ours, ref = OursRunner(cfg, pool), ReferenceRunner(scenario, pool)
        ours.run(min(0.1, args.seconds))  # warm-up: first calls, caches
        ref.run(min(0.1, args.seconds))
        runners[scenario] = (cfg, ours, ref)

    # the adapter's cost per reference step: calls per step x (adapter - direct) per call
    overhead_per_step = dict.fromkeys(args.scenario, 0.0)
    if adapter_used:
        print("rvo2 adapter cost, per call (best of 5; 'extra' = adapter - direct pyrvo, floored at 0 when "
              "subtracted):")
        for scenario in args.scenario:
            n = REFERENCE_HUMANS[scenario]
            per_step = adapter_calls_per_step(scenario, pool)
            cost = adapter_overhead(n)
            total = 0.0
            for name, calls in per_step.items():
                via, direct = cost.get(name, (0.0, 0.0))
                extra = via - direct
                total += calls * max(extra, 0.0)
                print(f"  {scenario:<7} {name:<20} {calls:6.2f} calls/step | adapter {via * 1e9:8.0f} ns | "
                      f"direct {direct * 1e9:8.0f} ns | extra {extra * 1e9:6.0f} ns")
            unknown = sorted(set(per_step) - set(cost))
            if unknown:
                print(f"  {scenario:<7} (calls not timed, counted as free: {', '.join(unknown)})")
            overhead_per_step[scenario] = total
            print(f"  {scenario:<7} => adapter overhead {total * 1e6:.2f} us per reference env step")

    samples = {s: {"ours": [], "ref": [], "est": [], "ratio": [], "ratio_est": [], "ep_ours": 0, "ep_ref": 0,
                   "st_ours": 0.0, "st_ref": 0.0} for s in args.scenario}
    for r in range(args.rounds):
        line = []
        for scenario in args.scenario:
            _, ours, ref = runners[scenario]
            order = (("ours", ours), ("ref", ref)) if r % 2 == 0 else (("ref", ref), ("ours", ours))
            got = {}
            for name, runner in order:
                got[name] = runner.run(args.seconds)
            s = samples[scenario]
            rate_ours, ep_ours = got["ours"]
            rate_ref, ep_ref = got["ref"]
            per_step = 1.0 / rate_ref - overhead_per_step[scenario]
            est = 1.0 / per_step if per_step > 0 else float("nan")
            s["ours"].append(rate_ours)
            s["ref"].append(rate_ref)
            s["est"].append(est)
            s["ratio"].append(rate_ours / rate_ref)
            s["ratio_est"].append(rate_ours / est)
            s["ep_ours"] += ep_ours
            s["ep_ref"] += ep_ref
            s["st_ours"] += rate_ours * args.seconds
            s["st_ref"] += rate_ref * args.seconds
            line.append(f"{scenario} ours {rate_ours:,.0f} ref {rate_ref:,.0f}")
        print(f"round {r + 1}/{args.rounds}: " + " | ".join(line), flush=True)

    header = (f"| {'scenario':<8} | {'humans':>6} | {'ours steps/s':>12} | {'reference steps/s (raw)':>23} | "
              f"{'reference est. without shim':>27} | {'ratio ours/reference':>20} | {'ratio ours/est.':>15} |")
    rule = "+" + "-" * (len(header) - 2) + "+"
    print(rule)
    print(header)
    print(rule)
    for scenario in args.scenario:
        cfg = runners[scenario][0]
        s = samples[scenario]
        med = {key: statistics.median(s[key]) for key in ("ours", "ref", "est", "ratio", "ratio_est")}
        print(f"| {scenario:<8} | {cfg.human_num:>6} | {med['ours']:>12,.0f} | {med['ref']:>23,.0f} | "
              f"{med['est']:>27,.0f} | {med['ratio']:>19.2f}x | {med['ratio_est']:>14.2f}x |")
    print(rule)
    print("ratios: median of the per-round ratios; 'est.' = raw reference time per step minus the adapter's measured "
          "per-step cost (an estimate; 'est.' = raw when no adapter is used).")
    for scenario in args.scenario:
        s = samples[scenario]
        lo = min(s["ours"]), max(s["ours"]), min(s["ref"]), max(s["ref"])
        print(f"  {scenario}: range over rounds ours {lo[0]:,.0f}..{lo[1]:,.0f}, reference {lo[2]:,.0f}..{lo[3]:,.0f}; "
              f"episodes ended ours {s['ep_ours']} (~{s['st_ours'] / max(s['ep_ours'], 1):.0f} steps each), "
              f"reference {s['ep_ref']} (~{s['st_ref'] / max(s['ep_ref'], 1):.0f} steps each)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
