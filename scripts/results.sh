#!/usr/bin/env bash
# Reproduce docs/results.md: the paper's tables on test cases 0..999 for both scenarios (shipped models),
# then the benchmarks. Writes outputs/*.json and outputs/*.txt. About 30 min on the 2-core dev machine.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/bootstrap.sh"
# shellcheck disable=SC1091
. "$REPO/scripts/env.sh"
cd "$REPO"
mkdir -p outputs
# Table I/II on the simulator as it is, then the same models on the old dynamics and the paired comparison
OLD=(--sim regoal_resets_velocity=false --sim regoal_count=consecutive --sim timeout_rule=time_limit)
for scenario in simple complex; do
  sg-dqn-nav table --scenario "$scenario" --cases 1000 --first-case 0 --json-dir outputs/fidelity --no-progress \
    | tee "outputs/table_$scenario.txt"
  sg-dqn-nav table --scenario "$scenario" --cases 1000 --first-case 0 --json-dir outputs/oldsim --no-progress \
    "${OLD[@]}" | tee "outputs/table_oldsim_$scenario.txt"
done
# the ablation row: the SG-DQN model without planning (d = 0)
for scenario in simple complex; do
  sg-dqn-nav evaluate --policy sg_dqn --planning-depth 0 --scenario "$scenario" --cases 1000 --no-progress \
    --json "outputs/fidelity/sg_dqn_d0_$scenario.json" | tee "outputs/ablation_sg_dqn_d0_$scenario.txt"
done
python benchmarks/paired_outcomes.py outputs/oldsim outputs/fidelity | tee outputs/paired_outcomes.txt
python benchmarks/bench_methods.py | tee outputs/bench_methods.txt
python benchmarks/replay_reference.py | tee outputs/replay_reference.txt
python benchmarks/bench_sim.py | tee outputs/bench_sim.txt
python benchmarks/bench_planner.py --model sg_dqn_nav/models/sg_dqn_complex.pt | tee outputs/bench_planner.txt
python benchmarks/bench_train_seeds.py --episodes 100 | tee outputs/bench_train_seeds.txt
python benchmarks/bench_train_seeds.py --updates --seeds-counts 1 2 6 | tee outputs/bench_train_updates.txt
