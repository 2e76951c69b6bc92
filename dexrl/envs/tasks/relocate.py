"""Object relocation: pick the ball up and carry it to the green target."""

import numpy as np

from .base import Outcome, SimArrays, Task, norm


class Relocate(Task):
    name = "relocate"
    horizon = 200
    success_steps = 25
    obs_dim = 39
    act_dim = 30
    object_body = "Object"
    object_rest_height = 0.035  # the ball's centre on the table: its radius
    randomisation = (
        ("body_pos", "Object", 0, -0.15, 0.15),
        ("body_pos", "Object", 1, -0.15, 0.3),
        ("site_pos", "target", 0, -0.2, 0.2),
        ("site_pos", "target", 1, -0.2, 0.2),
        ("site_pos", "target", 2, 0.15, 0.35),
    )
    state_fields = {"obj_pos": ("body_pos", "Object"), "target_pos": ("site_pos", "target")}
    derived_state_keys = ("hand_qpos", "palm_pos")  # parts of qpos and the palm's position

    def __init__(self, model):
        super().__init__(model)
        self.obj, self.palm, self.target = self.body("Object"), self.site("S_grasp"), self.site("target")

    def _points(self, sim: SimArrays):
        return sim.xpos[:, self.obj], sim.site_xpos[:, self.palm], sim.site_xpos[:, self.target]

    def observe(self, sim):
        obj, palm, target = self._points(sim)
        return np.concatenate([sim.qpos[:, :30], palm - obj, palm - target, obj - target], 1)

    def evaluate(self, sim, size):
        obj, palm, target = self._points(sim)
        dist = norm(obj - target)
        # the released code's threshold, 5 mm above the ball at rest; a resized ball rests higher or lower
        lifted = obj[:, 2] > 0.04 + self.object_rest_height * (size - 1.0)
        reward = -0.1 * norm(palm - obj)
        reward = reward + lifted * (1.0 - 0.5 * norm(palm - target) - 0.5 * dist)
        reward = reward + 10.0 * (dist < 0.1) + 20.0 * (dist < 0.05)
        return Outcome(reward, dist < 0.1, np.zeros_like(lifted))
