"""In-hand pen repositioning: turn the pen to the target orientation."""

import numpy as np

from ..rotations import euler2quat
from .base import Outcome, SimArrays, Task, norm


class Pen(Task):
    name = "pen"
    horizon = 100
    success_steps = 20
    obs_dim = 45
    act_dim = 24
    object_body = "Object"
    randomisation = (("body_quat", "target", 0, -1.0, 1.0), ("body_quat", "target", 1, -1.0, 1.0))
    state_fields = {"desired_orien": ("body_quat", "target")}

    def __init__(self, model):
        super().__init__(model)
        self.obj, self.target, self.eps_ball = self.body("Object"), self.body("target"), self.site("eps_ball")
        self.obj_top, self.obj_bottom = self.site("object_top"), self.site("object_bottom")
        self.tar_top, self.tar_bottom = self.site("target_top"), self.site("target_bottom")

    def randomise(self, fields, ids, u):
        """The table's entries are the target's Euler angles, written as its quaternion."""
        euler = np.zeros((len(ids), 3))
        for k, (_, _, component, low, high) in enumerate(self.randomisation):
            euler[:, component] = low + (high - low) * u[:, k]
        fields["body_quat"][ids, self.target] = euler2quat(euler)

    def _axes(self, sim: SimArrays):
        pen = sim.site_xpos[:, self.obj_top] - sim.site_xpos[:, self.obj_bottom]
        tar = sim.site_xpos[:, self.tar_top] - sim.site_xpos[:, self.tar_bottom]
        return pen / norm(pen)[:, None], tar / norm(tar)[:, None]

    def observe(self, sim):
        pen_pos, desired = sim.xpos[:, self.obj], sim.site_xpos[:, self.eps_ball]
        pen_axis, tar_axis = self._axes(sim)
        return np.concatenate(
            [sim.qpos[:, :-6], pen_pos, sim.qvel[:, -6:], pen_axis, tar_axis, pen_pos - desired, pen_axis - tar_axis], 1
        )

    def evaluate(self, sim, size):
        pen_pos = sim.xpos[:, self.obj]
        pen_axis, tar_axis = self._axes(sim)
        dist = norm(pen_pos - sim.site_xpos[:, self.eps_ball])
        similarity = (pen_axis * tar_axis).sum(1)
        dropped = pen_pos[:, 2] < 0.075
        close = dist < 0.075
        reward = -dist + similarity + 10.0 * (close & (similarity > 0.9)) + 50.0 * (close & (similarity > 0.95))
        reward = reward - 5.0 * dropped
        return Outcome(reward, close & (similarity > 0.95), dropped)
