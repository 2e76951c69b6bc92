"""The benchmark scripts still run against the code they measure (a tiny budget; their numbers are in docs/)."""

import sys
from pathlib import Path

import pytest
from shared_data import DOOR_DEMOS, needs_shared

BENCH = Path(__file__).resolve().parents[1] / "bench"


@needs_shared
def test_dapg_iteration_times_an_iteration_and_its_pure_simulation(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(BENCH))
    monkeypatch.delitem(sys.modules, "dapg_iteration", raising=False)
    import dapg_iteration

    dapg_iteration.main(["--iterations", "1", "--trajectories", "4", "--threads", "1", "--demos", str(DOOR_DEMOS)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("iteration 1: whole ")
    whole, sampling, update, pure, ratio = (float(x) for x in lines[-1].strip("|").split("|"))
    assert whole == pytest.approx(sampling + update, abs=0.011) and pure > 0
    # one iteration: the median ratio is whole / pure, up to the table's rounding to 0.01 s
    assert (whole - 0.005) / (pure + 0.005) <= ratio <= (whole + 0.005) / max(pure - 0.005, 1e-9)
