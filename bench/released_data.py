"""Where the paper's released data lies for the benchmarks: ../shared, or $DEXRL_SHARED (as for the tests)."""

import os
from pathlib import Path

SHARED = Path(os.environ.get("DEXRL_SHARED", Path(__file__).resolve().parents[2] / "shared"))
HAND_DAPG = SHARED / "demos" / "hand_dapg"
DOOR_DEMOS = HAND_DAPG / "door-v0_demos.pickle"
POLICIES = HAND_DAPG / "policies"
