"""Hammering: pick up the hammer and drive the nail into the board."""

import numpy as np

from ..rotations import quat2euler
from .base import Outcome, SimArrays, Task, norm


class Hammer(Task):
    name = "hammer"
    horizon = 200
    success_steps = 25
    obs_dim = 46
    act_dim = 26
    object_body = "Object"
    object_rest_height = 0.035  # its origin's height above the table (z = 0); it starts 1 cm above and drops
    randomisation = (("body_pos", "nail_board", 2, 0.1, 0.25),)
    state_fields = {"board_pos": ("body_pos", "nail_board")}
    derived_state_keys = ("target_pos",)  # the nail's position, which follows from board_pos

    def __init__(self, model):
        super().__init__(model)
        self.obj, self.palm = self.body("Object"), self.site("S_grasp")
        self.nail, self.tool, self.goal = self.site("S_target"), self.site("tool"), self.site("nail_goal")
        self.touch = model.sensor_adr[model.sensor("S_nail").id]

    def observe(self, sim: SimArrays):
        return np.concatenate(
            [
                sim.qpos[:, :-6],
                np.clip(sim.qvel[:, -6:], -1.0, 1.0),
                sim.site_xpos[:, self.palm],
                sim.xpos[:, self.obj],
                quat2euler(sim.xquat[:, self.obj]),
                sim.site_xpos[:, self.nail],
                np.clip(sim.sensordata[:, self.touch, None], -1.0, 1.0),
            ],
            1,
        )

    def evaluate(self, sim, size):
        hammer, palm = sim.xpos[:, self.obj], sim.site_xpos[:, self.palm]
        head, nail, goal = sim.site_xpos[:, self.tool], sim.site_xpos[:, self.nail], sim.site_xpos[:, self.goal]
        dist = norm(nail - goal)
        reward = -0.1 * norm(palm - hammer) - norm(head - nail) - 10.0 * dist - 1e-2 * norm(sim.qvel)
        reward = reward + 2.0 * ((hammer[:, 2] > 0.04) & (head[:, 2] > 0.04))
        reward = reward + 25.0 * (dist < 0.02) + 75.0 * (dist < 0.01)
        return Outcome(reward, dist < 0.01, np.zeros(len(dist), bool))
