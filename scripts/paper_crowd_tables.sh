#!/usr/bin/env bash
# Table I and II on the paper's own 1000 test crowds: every committed seed's selected model evaluated on test cases
# 0..999 drawn as the reference code draws them (`--sim case_seeds=reference`: RandomState(2100 + case), the same
# starting crowds and new goals as the paper's test set), then the tables; results/paper_crowds/ holds one file
# per seed (rerun to resume). JOBS=2 in the environment: two evaluations at once (one per core).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
exec "$REPO/scripts/evaluate_seeds.sh" "${PAPER_CROWDS_OUT:-results/paper_crowds}" \
  "orca lm_sarl mp_rgl dueling_dqn sg_dqn" --sim case_seeds=reference
