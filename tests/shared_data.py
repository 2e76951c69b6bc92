"""Where the paper's released data lies (../shared, or $DEXRL_SHARED); never copied into the repo."""

import os
from pathlib import Path

import pytest

SHARED = Path(os.environ.get("DEXRL_SHARED", Path(__file__).resolve().parents[2] / "shared"))
HAND_DAPG = SHARED / "demos" / "hand_dapg"
DOOR_DEMOS = HAND_DAPG / "door-v0_demos.pickle"
needs_shared = pytest.mark.skipif(
    not (HAND_DAPG / "policies").is_dir() or not DOOR_DEMOS.is_file(),
    reason=f"hand_dapg data not found under {HAND_DAPG} (set DEXRL_SHARED)",
)


def expert(task: str) -> Path:
    return HAND_DAPG / "policies" / f"{task}-v0.pickle"
