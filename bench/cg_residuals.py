"""How far ten conjugate-gradient iterations get towards F⁻¹g in a real DAPG run.

Runs the main job (or any overrides) for a few iterations and prints, for each
NPG update, gᵀg (r·r at x₀ = 0) and r·r after each CG iteration from the run's
x₀ (0, or g with algo.cg_init=gradient).
On door the residual hardly falls, which is why CG's start and length change
the step (docs/algorithms.md, `cg_init`).

    python bench/cg_residuals.py --iterations 1 -- seed=1
"""

import argparse
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import dexrl.optim.npg as npg
from dexrl.cli._hydra import CONF_DIR, register_configs
from dexrl.experiment import Experiment


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=1)
    parser.add_argument("overrides", nargs="*", help="dexrl overrides, after --")
    args = parser.parse_args()

    traces = []
    solve = npg.conjugate_gradient

    def traced(Avp, b, iters=10, residual_tol=1e-10, x0=None, stop="relative"):
        trace = [(b @ b).item()]
        # the same CG, re-run for each iteration count to read the true r·r after it
        for k in range(1, iters + 1):
            x = solve(Avp, b, iters=k, residual_tol=0.0, x0=x0)
            r = b - Avp(x)
            trace.append((r @ r).item())
        traces.append(trace)
        return solve(Avp, b, iters=iters, residual_tol=residual_tol, x0=x0, stop=stop)

    npg.conjugate_gradient = traced
    register_configs()
    with initialize_config_dir(config_dir=str(Path(CONF_DIR).resolve()), version_base=None):
        cfg = compose("config", overrides=[f"iterations={args.iterations}", "progress=false", "wandb=false",
                                           *args.overrides])
    with tempfile.TemporaryDirectory() as run_dir:
        Experiment(OmegaConf.to_object(cfg), Path(run_dir)).run()
    for i, trace in enumerate(traces, 1):
        print(f"update {i}: g'g={trace[0]:.3g} r'r after 1..{len(trace) - 1} CG iterations:",
              " ".join(f"{v:.2g}" for v in trace[1:]))


if __name__ == "__main__":
    main()
