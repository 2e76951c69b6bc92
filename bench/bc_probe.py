"""Does behaviour cloning alone ever open the door? Success of cloned policies on door.

Clones the 25 human door demonstrations (or only the 6 that meet the success
criterion when replayed) with each BC loss for 5 and 30 epochs, and scores
each policy's mean and sampled actions on 100 fresh episodes. With the sparse
reward, DAPG's RL term has no signal until some sampled episode reaches the
goal, so this is the first thing to know about a sparse run. --demos probes
another demo file of the task, e.g. expert demos from `dexrl-demos generate`.
--log-stds also samples each clone with its log-std set to each given value
(--episodes episodes each) and counts the episodes with any goal step, i.e.
with a non-zero sparse return: can wider exploration give the RL term a signal?

    python bench/bc_probe.py [--demos PATH] [--task door] [--epochs 5 30] [--subsets all successful]
                             [--log-stds -1 0 --episodes 400]
"""

import argparse

import numpy as np
import torch

from released_data import DOOR_DEMOS

from dexrl.demos import load_demos
from dexrl.demos.replay import replay_demos
from dexrl.envs import make_env
from dexrl.evaluation import evaluate
from dexrl.losses import behaviour_cloning, set_normalisation_from_demos
from dexrl.policies import GaussianMLP, make_actor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", default=str(DOOR_DEMOS))
    parser.add_argument("--task", default="door")
    parser.add_argument("--epochs", type=int, nargs="+", default=[5, 30])
    parser.add_argument("--subsets", nargs="+", choices=["all", "successful"], default=["all", "successful"])
    parser.add_argument("--log-stds", type=float, nargs="*", default=[])
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    torch.set_num_threads(1)
    demos = load_demos(args.demos, args.task)
    replay = replay_demos(args.task, demos)
    print("demos meeting the success criterion on replay:", int(replay.success.sum()), "goal steps:", replay.goal_steps)
    successful = [d for d, ok in zip(demos, replay.success) if ok]
    env = make_env(args.task, 100, seed=5, threads=1)
    obs_dim, act_dim = env.task.obs_dim, env.task.act_dim
    subsets = {"all": demos, "successful": successful}
    for name in args.subsets:
        subset = subsets[name]
        for loss in ("mse", "nll"):
            for epochs in args.epochs:
                torch.manual_seed(0)
                obs = torch.tensor(np.concatenate([d["observations"] for d in subset]), dtype=torch.float32)
                act = torch.tensor(np.concatenate([d["actions"] for d in subset]), dtype=torch.float32)
                net = GaussianMLP(obs_dim, act_dim)
                set_normalisation_from_demos(net, obs, act)
                behaviour_cloning(net, obs, act, epochs=epochs, loss_type=loss)
                mean = evaluate(env, make_actor(net), 100).success_rate
                sampled = evaluate(env, make_actor(net), 100, stochastic=True).success_rate
                print(f"{name} {loss} {epochs} mean {mean} sampled {sampled} "
                      f"log_std {net.log_std.mean().item():.2f}", flush=True)
                for log_std in args.log_stds:
                    with torch.no_grad():
                        net.log_std.fill_(log_std)
                    stats = evaluate(env, make_actor(net), args.episodes, stochastic=True)
                    reached = (stats.goal_steps > 0).float().mean().item()
                    print(f"  log_std {log_std:+.2f}: sampled success {stats.success_rate} "
                          f"episodes with a goal step {reached:.4f} "
                          f"max goal steps {int(stats.goal_steps.max())}", flush=True)


if __name__ == "__main__":
    main()
