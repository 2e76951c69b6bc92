"""The ADROIT MJCF models, loaded from the gymnasium-robotics wheel.

dexrl does not copy the model files: it reads them where the wheel installed
them and applies the actuator edits that the paper's environments (mj_envs v0)
made after loading: position-servo gains of 10 on the wrist and 1 on the
fingers.
"""

from importlib.util import find_spec
from pathlib import Path

import mujoco
import numpy as np


def asset_dir() -> Path:
    spec = find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(
            "dexrl needs the ADROIT models from the gymnasium-robotics wheel: "
            "pip install gymnasium-robotics==1.4.2"
        )
    root = Path(list(spec.submodule_search_locations)[0])
    path = root / "envs" / "assets" / "adroit_hand"
    if not path.is_dir():
        raise FileNotFoundError(f"ADROIT assets not found at {path}")
    return path


def load_model(task: str) -> mujoco.MjModel:
    model = mujoco.MjModel.from_xml_path(str(asset_dir() / f"adroit_{task}.xml"))
    _set_servo_gains(model, "A_WRJ1", "A_WRJ0", gain=10.0)
    _set_servo_gains(model, "A_FFJ3", "A_THJ0", gain=1.0)
    return model


def _set_servo_gains(model: mujoco.MjModel, first: str, last: str, gain: float) -> None:
    lo, hi = model.actuator(first).id, model.actuator(last).id + 1
    model.actuator_gainprm[lo:hi, :3] = np.array([gain, 0.0, 0.0])
    model.actuator_biasprm[lo:hi, :3] = np.array([0.0, -gain, 0.0])
