"""The benchmark scripts still run against the code they measure (a tiny budget; their numbers are in docs/)."""

import json
import sys
from pathlib import Path

import pytest
from shared_data import DOOR_DEMOS, needs_shared

from dexrl.demos import load_demos

BENCH = Path(__file__).resolve().parents[1] / "bench"


@needs_shared
def test_dapg_iteration_times_an_iteration_and_its_pure_simulation(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(BENCH))
    monkeypatch.delitem(sys.modules, "dapg_iteration", raising=False)
    import dapg_iteration

    dapg_iteration.main(["--iterations", "1", "--trajectories", "4", "--threads", "1", "--demos", str(DOOR_DEMOS)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("iteration 1: whole ")
    timings = [float(x) for x in lines[-1].strip("|").split("|")]  # whole, sampling, update, pure, ratio
    assert len(timings) == 5 and all(t > 0 for t in timings)  # the table's row; its numbers are docs/'s


@needs_shared
def test_reproduce_makes_the_expert_demos_then_trains_on_them(monkeypatch, capsys, tmp_path):
    monkeypatch.syspath_prepend(str(BENCH))
    import reproduce

    tiny = ["trajectories_per_iter=2", "num_envs=2", "eval.episodes=2", "threads=1", "progress=false", "wandb=false"]
    reproduce.main(["hammer-dapg-sparse", "--seeds", "0", "--iterations", "1", "--out", str(tmp_path),
                    "--demo-episodes", "2", "--", *tiny])
    demos = tmp_path / "demos" / "hammer-expert-v0.hdf5"
    run = tmp_path / "hammer-dapg-sparse-expertdemos" / "seed0"
    config = json.loads((run / "config.json").read_text())
    assert config["demos"]["path"] == str(demos) and config["iterations"] == 1
    assert json.loads((run / "summary.json").read_text())["iterations"] == 1
    out = capsys.readouterr().out
    row = [cell.strip() for cell in out.strip().splitlines()[-1].strip("|").split("|")]
    assert f"out={demos}" in out and row[:4] == ["dapg", "sparse", "expert", "0"]
    summary = json.loads((run / "summary.json").read_text())
    assert row[7] == f"{summary['env_steps']:,}" == "400"  # 2 episodes of 200 steps; and the rates real ones
    assert float(row[9]) > 0 and float(row[10]) == pytest.approx(summary["env_steps"] / summary["wall_time_s"], abs=1)
    assert (tmp_path / "demos" / "hammer-generate" / ".hydra").is_dir()  # dexrl-demos' own folder: not in the repo
    assert len(load_demos(demos, "hammer")) == 2


def test_reproduce_refuses_a_missing_expert_before_any_run(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(BENCH))
    import reproduce

    with pytest.raises(SystemExit, match=r"the released pen expert .*nowhere/pen-v0.pickle is missing"):
        reproduce.main(["pen-dapg-sparse", "--out", str(tmp_path), "--experts", str(tmp_path / "nowhere")])
    assert not any(tmp_path.iterdir())


def test_sim_fingerprint_without_a_policy_repeats_and_tells_simulations_apart(monkeypatch):
    """--no-policy: numpy's seeded uniform actions, so the line depends on MuJoCo's stepping alone."""
    monkeypatch.syspath_prepend(str(BENCH))
    import sim_fingerprint

    first = sim_fingerprint.fingerprint("pen", None)
    assert len(first) == 12 and sim_fingerprint.fingerprint("pen", None) == first
    assert sim_fingerprint.fingerprint("pen", None, num_envs=4) != first
