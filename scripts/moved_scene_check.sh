#!/usr/bin/env bash
# Each shipped model (and ORCA) on test cases 0..999 as they are and with every episode turned and shifted by its own
# random rigid motion (`evaluate --moved-scenes 1`: a goal in any direction and place), then the two side by side.
# Results in results/moved_scenes/<policy>_<scenario>_{plain,moved}.json (a file that exists is kept: rerun to resume).
# Usage: scripts/moved_scene_check.sh [POLICIES]   (default: orca lm_sarl mp_rgl dueling_dqn sg_dqn)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${SG_DQN_NAV_NO_BOOTSTRAP:-}" ]; then
  "$REPO/scripts/bootstrap.sh" >/dev/null
  # shellcheck disable=SC1091
  . "$REPO/scripts/env.sh"
fi
cd "$REPO"
OUT="${MOVED_SCENES_OUT:-results/moved_scenes}"
CASES="${CASES:-1000}"
mkdir -p "$OUT"
for scenario in simple complex; do
  for policy in ${1:-orca lm_sarl mp_rgl dueling_dqn sg_dqn}; do
    for view in plain moved; do
      out="$OUT/${policy}_${scenario}_${view}.json"
      [ -f "$out" ] && continue
      extra=()
      [ "$view" = moved ] && extra=(--moved-scenes 1)
      sg-dqn-nav evaluate --policy "$policy" --scenario "$scenario" --cases "$CASES" --no-progress \
        --json "$out.tmp" "${extra[@]}" >/dev/null
      python scripts/brief_result.py "$out.tmp" "$out"
      rm -f "$out.tmp"
    done
  done
done
OUT="$OUT" python - <<'PY'
import glob, json, os
out = os.environ["OUT"]
print("| model | scenario | success as is | success moved | difference | nav. time as is / moved (s) | same outcome |")
print("|---|---|---|---|---|---|---|")
for plain in sorted(glob.glob(f"{out}/*_plain.json")):
    moved = plain.replace("_plain.json", "_moved.json")
    if not os.path.exists(moved):
        continue
    a, b = json.load(open(plain)), json.load(open(moved))
    same = sum(x["outcome"] == y["outcome"] for x, y in zip(a["episodes"], b["episodes"]))
    print(f"| {a['policy']}{'' if a['policy'] == 'orca' else ' (shipped)'} | {a['scenario']} | {a['success']:.3f} | {b['success']:.3f} | "
          f"{b['success'] - a['success']:+.3f} | {a['nav_time']:.2f} / {b['nav_time']:.2f} | {same} of {len(a['episodes'])} |")
PY
