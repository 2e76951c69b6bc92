"""The paper's off-policy baselines: DDPG and DDPGfD, on torchrl's DDPGLoss, SoftUpdate and replay buffers."""

from .ddpg import DDPGAgent
from .loss import DDPGfDLoss
from .replay import ReplayMemory
from .transitions import episode_transitions, nstep_window

__all__ = ["DDPGAgent", "DDPGfDLoss", "ReplayMemory", "episode_transitions", "nstep_window"]
