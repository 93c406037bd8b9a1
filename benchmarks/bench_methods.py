"""Decision time per method (the paper's "Run Time" column), interleaved on the same states, one torch thread.

    . scripts/env.sh && python benchmarks/bench_methods.py [--repeats 3] [--states 300]

Every method's ``predict`` (world-frame state in, velocity out) on the reference decision states
``shared/reference/decision_states/ref_states_h{5,10}.npz`` (the states the reference planner was timed on).
The methods take turns state by state (orca, lm_sarl, mp_rgl, dueling_dqn, sg_dqn on state i, then all on
state i + 1), so a change of machine speed during the run hits all of them alike; the ratio to SG-DQN is what
compares across machines (the paper: LM-SARL 4.2x / 3.8x, MP-RGL 2.3x / 2.1x SG-DQN's time, simple / complex).
Latency does not depend on the weights: each learned method runs its shipped model if there is one, else an
untrained network of the same sizes (said in the output).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench_planner import load_states  # noqa: E402

from crowd_sim_node.config import SimConfig  # noqa: E402
from sg_dqn_nav.paper import PAPER_ROWS  # noqa: E402
from sg_dqn_nav.methods import make_learner  # noqa: E402
from sg_dqn_nav.common.registry import TABLE_POLICIES  # noqa: E402
from sg_dqn_nav.methods import make_policy  # noqa: E402
from sg_dqn_nav.common.checkpoint import shipped_model  # noqa: E402
from sg_dqn_nav.training.config import TrainConfig  # noqa: E402


def policies_for(scenario: str, tmp: Path) -> dict:
    cfg = SimConfig.for_scenario(scenario)
    out = {}
    for name in TABLE_POLICIES:
        model, source = None, ""
        if name != "orca":
            try:
                model, source = str(shipped_model(scenario, name)), "shipped"
            except FileNotFoundError:
                learner = make_learner(name, TrainConfig(policy=name, scenario=scenario), cfg, [0])
                model = str(learner.save_seed_checkpoint(0, tmp / f"{name}_{scenario}.pt", cfg, {"policy": name}))
                source = "untrained, same sizes"
        out[name] = (make_policy(name, cfg, model), source)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="passes over the states; the median pass is reported")
    parser.add_argument("--states", type=int, default=300, help="timed states per pass (after 20 warm-up states)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"python {platform.python_version()} torch {torch.__version__}, 1 thread, "
          f"load average {os.getloadavg()[0]:.2f}")
    print("| scenario (humans) | method | model | p50 (ms) | p99 (ms) | p50 / SG-DQN | paper (ms) | paper / SG-DQN |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for scenario, n in (("simple", 5), ("complex", 10)):
            robot, humans = load_states(n)
            policies = policies_for(scenario, Path(tmp))
            for i in range(20):  # warm-up (SG-DQN builds its traces on the first call)
                for p, _ in policies.values():
                    p.predict(robot[i], humans[i])
            passes = {name: [] for name in policies}
            for _ in range(args.repeats):
                times = {name: [] for name in policies}
                for i in range(20, 20 + min(args.states, len(robot) - 20)):
                    for name, (p, _) in policies.items():
                        t0 = time.perf_counter()
                        p.predict(robot[i], humans[i])
                        times[name].append((time.perf_counter() - t0) * 1e3)
                for name in policies:
                    passes[name].append(np.array(times[name]))
            med = {}
            for name, runs in passes.items():
                p50s = [np.percentile(r, 50) for r in runs]
                med[name] = runs[int(np.argsort(p50s)[len(p50s) // 2])]
            ref = np.percentile(med["sg_dqn"], 50)
            paper_ref = PAPER_ROWS[scenario]["sg_dqn"]["run_time_ms"]
            for name, (_, source) in policies.items():
                p50, p99 = np.percentile(med[name], 50), np.percentile(med[name], 99)
                paper = PAPER_ROWS[scenario].get(name, {}).get("run_time_ms", float("nan"))
                print(f"| {scenario} ({n}) | {name} | {source or '-'} | {p50:.3f} | {p99:.3f} | {p50 / ref:.2f} | "
                      f"{paper:.2f} | {paper / paper_ref:.2f} |", flush=True)


if __name__ == "__main__":
    main()
