#!/usr/bin/env bash
# Table I and II over the paper's six seeds (7 17 27 37 47 57) from the committed per-seed results under
# results/ (no evaluation: seconds). Every file is one seed's selected model on test cases 0..999; the
# `seeds` column says how many a method has so far (docs/results.md "Training plan"). ORCA is deterministic:
# one run. The baselines' seeds come from the sweeps' archives (`sg-dqn-nav archive SWEEP --to
# results/runs/sweep_...`), LM-SARL complex seed 7 from its separate 10,000-episode run.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/bootstrap.sh" >/dev/null
# shellcheck disable=SC1091
. "$REPO/scripts/env.sh"
cd "$REPO"
shopt -s nullglob
R=results/runs
files=(
  results/orca/orca_*_test.json
  "$R"/sg_dqn_simple_seeds17-47_2026-12-18/seed_*/test_metrics.json    # seeds 7 17 27 37 47
  "$R"/sg_dqn_simple_seed57_2026-12-18/test_metrics.json
  "$R"/sg_dqn_complex_seed7_2026-12-18/test_metrics.json
  "$R"/sg_dqn_complex_seeds17-27_2026-12-18/seed_*/test_metrics.json
  "$R"/sg_dqn_complex_seed37_2026-12-18/test_metrics.json
  "$R"/sg_dqn_complex_seeds47-57_2026-12-18/seed_*/test_metrics.json
  "$R"/lm_sarl_complex_seed7_2026-12-18/test_metrics.json
  "$R"/sweep_*/*/seed_*/test_metrics.json
  # issue 41's variant (its own row, "sg_dqn + counterfactual": target copy every 50, K = 5, 20 updates)
  "$R"/sg_dqn_counterfactual_simple_2026-12-25/seed_*/test_metrics.json
  "$R"/sg_dqn_counterfactual_complex_2026-12-25/seed_*/test_metrics.json
)
# the input-frame issue's groups, two seeds each so far (their sweeps' manifests name them by training recipe:
# "sg_dqn + reference inputs", "sg_dqn + reference forms [updates_per_episode=51]")
sweeps=(results/input_frame/sweep_sg_dqn_*_reference results/input_frame/sweep_sg_dqn_*_reference_forms)
sg-dqn-nav table --results "${files[@]}" --sweep "${sweeps[@]}" "$@"
