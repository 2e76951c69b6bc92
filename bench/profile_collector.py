"""Where dexrl's env + torchrl Collector spends its time: cProfile of two batches.

Uses env_throughput.py's policy ((32, 32) tanh MLP, random init, tanh output).

    python bench/profile_collector.py --num-envs 64
"""

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

sys.path.insert(0, str(Path(__file__).parent))
import env_throughput  # noqa: E402

from dexrl.envs import make_env  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--num-envs", type=int, default=64)
    args = parser.parse_args()
    torch.set_num_threads(1)
    n = args.num_envs
    env = make_env("door", n, seed=0)
    policy = TensorDictModule(env_throughput.make_net(39, 28, 0), in_keys=["observation"], out_keys=["action"])
    collector = Collector(env, policy, frames_per_batch=n * 200, total_frames=-1, auto_register_policy_transforms=False)
    batches = iter(collector)
    next(batches)  # warm-up
    profile = cProfile.Profile()
    profile.enable()
    start = time.perf_counter()
    for _ in range(2):
        next(batches)
    elapsed = time.perf_counter() - start
    profile.disable()
    print(f"steps/s {2 * n * 200 / elapsed:.0f}")
    pstats.Stats(profile).sort_stats("tottime").print_stats(18)


if __name__ == "__main__":
    main()
