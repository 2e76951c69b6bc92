"""A released expert's success rate in dexrl's env and in Gymnasium-Robotics v1, side by side.

Both use the expert's mean action, the paper's horizon and success criterion
(v1 reports only a per-step success flag; pen episodes also end when the pen
drops, as in the released env). A gap beyond the binomial spread would point
at an env difference.

    python bench/expert_vs_gymnasium.py --task pen --episodes 400
"""

import argparse
import math

import gymnasium as gym
import gymnasium_robotics
import torch

from released_data import POLICIES

from dexrl.envs import TASKS, make_env
from dexrl.evaluation import evaluate
from dexrl.policies import load_policy, make_actor

V1 = {"door": "AdroitHandDoor-v1", "hammer": "AdroitHandHammer-v1", "pen": "AdroitHandPen-v1",
      "relocate": "AdroitHandRelocate-v1"}


def v1_success_rate(task: str, net, episodes: int) -> float:
    gym.register_envs(gymnasium_robotics)
    env = gym.make(V1[task]).unwrapped
    spec = TASKS[task]
    successes = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        goal_steps = 0
        for _ in range(spec.horizon):
            with torch.no_grad():
                action = net(torch.as_tensor(obs, dtype=torch.float32))[0].double().numpy()
            obs, _, _, _, info = env.step(action)
            goal_steps += bool(info["success"])
            if task == "pen" and env.data.xpos[env.obj_body_id][2] < 0.075:
                break
        successes += goal_steps > spec.success_steps
    return successes / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="pen", choices=list(V1))
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--policy", default=None, help="default: the released expert in ../shared")
    args = parser.parse_args()
    torch.set_num_threads(1)
    path = args.policy or POLICIES / f"{args.task}-v0.pickle"
    net = load_policy(path, TASKS[args.task].obs_dim, TASKS[args.task].act_dim)
    ours = evaluate(make_env(args.task, num_envs=100, seed=0), make_actor(net), args.episodes).success_rate
    theirs = v1_success_rate(args.task, net, args.episodes)
    spread = math.sqrt(max(ours * (1 - ours), 1e-12) / args.episodes)
    print(f"task={args.task} episodes={args.episodes} dexrl={ours:.3f} gymnasium_v1={theirs:.3f} "
          f"binomial_std={spread:.3f} difference={ours - theirs:+.3f}")


if __name__ == "__main__":
    main()
