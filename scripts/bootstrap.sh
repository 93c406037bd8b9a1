#!/usr/bin/env bash
# Idempotent set-up of a fresh machine: venv, pinned dependencies, colcon build.
# Usage: scripts/bootstrap.sh   (then: source scripts/env.sh)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null || PY=python3
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)'; then
  echo "bootstrap: Python 3.11 is required (the ROS 2 Jazzy wheels on PyPI are cp311); found $("$PY" --version)" >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
touch .venv/COLCON_IGNORE
# Re-install only when the pinned list changed since the last successful install.
STAMP=.venv/.requirements.sha
WANT="$(sha256sum requirements/constraints.txt | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null)" != "$WANT" ]; then
  .venv/bin/pip install --quiet -r requirements/constraints.txt
  echo "$WANT" > "$STAMP"
fi
export VIRTUAL_ENV="$REPO/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# colcon gives the lib/sg_dqn_nav/<exe> layout that `ros2 run` uses; --symlink-install keeps the
# installed package pointing at this checkout. The venv is an ament prefix for rclpy's package index only
# (scripts/env.sh), not a colcon workspace: colcon warned about its missing local_setup files, so the build
# sees AMENT_PREFIX_PATH without it (a sourced ROS install stays).
BUILD_PREFIX_PATH="$(printf '%s' "${AMENT_PREFIX_PATH:-}" | tr ':' '\n' | { grep -vx "$VIRTUAL_ENV" || true; } | paste -sd: -)"
AMENT_PREFIX_PATH="$BUILD_PREFIX_PATH" colcon --log-base log build --symlink-install --base-paths . \
  --event-handlers console_direct- >/dev/null
for exe in sg-dqn-nav sg-dqn-nav-demo; do
  ln -sf "$REPO/install/sg_dqn_nav/lib/sg_dqn_nav/$exe" "$VIRTUAL_ENV/bin/$exe"
done
echo "bootstrap: ok ($(.venv/bin/python --version), workspace in $REPO/install)"
