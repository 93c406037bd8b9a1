"""Where the project's shared reference data lives (``shared/reference/<kind>``: orca_cases, ref_episodes,
decision_states): ``$SG_DQN_NAV_SHARED`` if set, else ``shared/`` beside the repository folder (the dev and
CI layout), else inside it."""
from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def reference_dir(kind: str) -> Path | None:
    """``.../shared/reference/<kind>`` if it exists in one of the places above, else None."""
    env = os.environ.get("SG_DQN_NAV_SHARED")
    for shared in ([Path(env)] if env else []) + [REPO.parent / "shared", REPO / "shared"]:
        candidate = shared / "reference" / kind
        if candidate.is_dir():
            return candidate
    return None


def require_reference_dir(kind: str) -> Path:
    """:func:`reference_dir`, or a FileNotFoundError that says where it was looked for."""
    found = reference_dir(kind)
    if found is None:
        raise FileNotFoundError(f"shared/reference/{kind} not found: set SG_DQN_NAV_SHARED to the shared/ folder "
                                f"or put it beside the repository ({REPO.parent / 'shared'})")
    return found
