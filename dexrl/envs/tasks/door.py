"""Door opening: undo the latch and swing the door open."""

import numpy as np

from .base import Outcome, SimArrays, Task, norm


class Door(Task):
    name = "door"
    horizon = 200
    success_steps = 25
    obs_dim = 39
    act_dim = 28
    object_body = "door"
    size_scale_refused = "the door panel hangs on a hinge in a fixed frame, and a scaled panel jams or gapes"
    randomisation = (
        ("body_pos", "frame", 0, -0.3, -0.2),
        ("body_pos", "frame", 1, 0.25, 0.35),
        ("body_pos", "frame", 2, 0.252, 0.35),
    )
    state_fields = {"door_body_pos": ("body_pos", "frame")}

    def __init__(self, model):
        super().__init__(model)
        self.hinge = model.jnt_qposadr[model.joint("door_hinge").id]
        self.latch = model.jnt_qposadr[model.joint("latch").id]
        self.palm, self.handle = self.site("S_grasp"), self.site("S_handle")

    def observe(self, sim: SimArrays):
        hinge = sim.qpos[:, self.hinge, None]
        palm, handle = sim.site_xpos[:, self.palm], sim.site_xpos[:, self.handle]
        door_open = np.where(hinge > 1.0, 1.0, -1.0)
        return np.concatenate(
            [sim.qpos[:, 1:28], sim.qpos[:, self.latch, None], hinge, palm, handle, palm - handle, door_open], 1
        )

    def evaluate(self, sim, size):
        hinge = sim.qpos[:, self.hinge]
        palm, handle = sim.site_xpos[:, self.palm], sim.site_xpos[:, self.handle]
        reward = -0.1 * norm(palm - handle) - 0.1 * (hinge - 1.57) ** 2 - 1e-5 * (sim.qvel**2).sum(1)
        reward = reward + 2.0 * (hinge > 0.2) + 8.0 * (hinge > 1.0) + 10.0 * (hinge > 1.35)
        return Outcome(reward, hinge >= 1.35, np.zeros(len(hinge), bool))
