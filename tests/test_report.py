"""dexrl-report on synthetic run folders with known numbers: Table I, curves, report.html, skipped runs."""

import csv
import json
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from commands import REPO, report_cli
from dexrl.report import write_report
from dexrl.report.curves import band, bands_by_task
from dexrl.report.figures import curves_figure, method_colors
from dexrl.report.grid import write_grid
from dexrl.experiment.experiment import claim_run_folder
from dexrl.report.html import _video
from dexrl.report.runs import Skipped, label_variants, read_run



def write_run(root: Path, task: str, algo: str, reward: str, seed: int, n=None, train=(), evals=(), steps=(),
              horizon=200, finished=True, demos=None, algo_config=(), task_config=(), final_success=0.5) -> Path:
    """A run folder as dexrl writes it: config.json, metrics/scalars/*.csv, summary.json if finished.

    Its mean policy reaches 90 % one iteration after its sampled episodes (N + 1), so the two Ns differ.
    demos: the config's demos.name (None: a config written before that key existed);
    algo_config, task_config: (key, value) pairs of the config's algo and task sections besides their names."""
    run = root / f"{task}-{algo}-{reward}{'' if demos is None else '-' + demos}" / f"seed{seed}"
    scalars = run / "metrics" / "scalars"
    (scalars / "train").mkdir(parents=True)
    (scalars / "eval").mkdir()
    config = {"task": {"name": task, **dict(task_config)}, "algo": {"name": algo, "rl": True, **dict(algo_config)}, "reward": {"type": reward}, "seed": seed,
              "iterations": 100, "trajectories_per_iter": 200}
    if demos is not None:
        config["demos"] = {"name": demos, "source": "file", "path": f"{demos}.hdf5"}
    (run / "config.json").write_text(json.dumps(config))
    for name, values, first in (("train/success_rate", train, 1), ("eval/success_rate", evals, 0),
                                ("env_steps", steps, 1)):
        (scalars / f"{name}.csv").write_text("".join(f"{i},{v}\n" for i, v in enumerate(values, first)))
    if finished:
        summary = {"task": task, "algo": algo, "reward": reward, "seed": seed, "iterations": 100,
                   "iterations_to_90": n, "iterations_to_90_eval": None if n is None else n + 1,
                   "final_success_rate": final_success, "env_steps": 0,
                   "wall_time_s": 3600.0, "trajectories_per_iter": 200, "horizon": horizon}
        (run / "summary.json").write_text(json.dumps(summary))
    return run


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Door: DAPG sparse N = 40, 44, ∞ and NPG shaped N = 146, 150; pen DAPG sparse N = 30 (horizon 100);
    hammer NPG sparse ∞, ∞, one corrupt summary.json, one run in progress; one failed job, one bad config."""
    root = tmp_path_factory.mktemp("runs")
    write_run(root, "door", "dapg", "sparse", 0, n=40, train=[0.5, 0.95], evals=[0.0, 0.6, 1.0], steps=[40000, 80000],
              final_success=0.1)
    write_run(root, "door", "dapg", "sparse", 1, n=44, train=[0.3, 0.85], evals=[0.0, 0.2, 0.9], steps=[40000, 80000],
              final_success=0.5)
    write_run(root, "door", "dapg", "sparse", 2, n=None, train=[0.1, 0.2], evals=[0.0], steps=[39000, 79000],
              final_success=0.6)
    no_demos = [("bc_epochs", 0), ("lam0", 0.0)]  # plain NPG; seed 1 as older dexrl recorded it: the default demos
    write_run(root, "door", "npg", "shaped", 0, n=146, train=[0.1], demos="none", algo_config=no_demos)
    write_run(root, "door", "npg", "shaped", 1, n=150, train=[0.2], demos="human", algo_config=no_demos)
    pen = write_run(root, "pen", "dapg", "sparse", 0, n=30, train=[0.9], horizon=100)
    summary = json.loads((pen / "summary.json").read_text())
    (pen / "summary.json").write_text(json.dumps({**summary, "versions": {"mujoco": "4.0.1", "torch": "2.13.0"}}))
    write_run(root, "door", "dapg", "sparse", 0, n=12, train=[0.95], demos="expert")  # not the paper's demos
    write_run(root / "more", "hammer", "npg", "sparse", 0, train=[0.0])
    write_run(root / "more", "hammer", "npg", "sparse", 1, train=[0.0])
    corrupt = write_run(root / "more", "hammer", "npg", "sparse", 2, n=3)
    (corrupt / "summary.json").write_text('{"iterations_to_90": 3, "iterat')
    running = write_run(root / "more", "hammer", "npg", "sparse", 3, train=[0.1, 0.2, 0.3], finished=False)
    with open(running / "metrics" / "scalars" / "train" / "success_rate.csv", "a") as f:
        f.write("4,")  # a line being written
    failed = root / "more" / "hammer-dapg-sparse" / "seed0"
    (failed / ".hydra").mkdir(parents=True)
    (failed / ".hydra" / "config.yaml").write_text("task: {name: hammer}\nalgo: {name: dapg}\n")
    (failed / "error.txt").write_text("demo file /nowhere does not exist\n\nTraceback ...")
    refused = root / "more" / "door-dapg-sparse" / "seed5"  # what a run refused at start leaves: Hydra's files
    (refused / ".hydra").mkdir(parents=True)
    (refused / ".hydra" / "config.yaml").write_text("task: {name: door}\nalgo: {name: dapg}\nreward: {type: sparse}\n"
                                                     "seed: 5\n")
    (refused / "run.lock").touch()
    (refused / "train.log").touch()
    garbled = root / "more" / "relocate-dapg-sparse" / "seed0"
    (garbled / ".hydra").mkdir(parents=True)
    (garbled / ".hydra" / "config.yaml").write_text("task: [unclosed\n")
    (root / "multirun.yaml").write_text("hydra: {}\n")
    for tool, config in (("replay", "task: {name: door}\npath: demos.pickle\n"),
                         ("generate", "task: {name: door}\npolicy: expert.pickle\nnoise: 0.1\n")):
        (root / "demos" / tool / ".hydra").mkdir(parents=True)  # dexrl-demos folders: neither runs nor evaluations
        (root / "demos" / tool / ".hydra" / "config.yaml").write_text(config)
    evaluation = root / "eval" / "relocate"
    write_grid([{"mass_scale": m, "size_scale": s, "success_rate": v, "mean_return": 1.0, "episodes": 10}
                for (m, s), v in zip([(0.5, 0.8), (0.5, 1.2), (1.5, 0.8), (1.5, 1.2)], [1.0, 0.9, 0.4, 0.1])],
               evaluation, "relocate", {"task": "relocate", "policy": "relocate.pt", "reward": "sparse", "seed": 0,
                                        "actions": "mean action"})
    (evaluation / "video_0.mp4").write_bytes(b"not really a video")
    return root


@pytest.fixture(scope="module")
def report(sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return write_report([sweep], out), out


def table(out: Path) -> dict:
    """The rows on the paper's (human) demos or none, by (task, algo, reward)."""
    with open(out / "table1.csv", newline="") as f:
        return {(r["task"], r["algo"], r["reward"]): r for r in csv.DictReader(f) if r["demos"] in ("human", "none")}


def test_table_one_has_the_known_medians_spreads_and_hours(report):
    _, out = report
    rows = table(out)
    assert set(rows) == {("door", "dapg", "sparse"), ("door", "npg", "shaped"), ("pen", "dapg", "sparse"),
                         ("hammer", "npg", "sparse")}
    expert = [r for r in csv.DictReader(open(out / "table1.csv")) if r["demos"] == "expert"]
    assert [(r["task"], r["algo"], r["reward"], r["n_median"], r["paper_n"]) for r in expert] == [
        ("door", "dapg", "sparse", "12.0", "")]  # its own row: runs on other demos are not pooled
    dapg = rows["door", "dapg", "sparse"]
    assert (dapg["seeds"], dapg["n_median"], dapg["n_min"], dapg["n_max"]) == ("3", "44.0", "40.0", "inf")
    assert dapg["n_per_seed"] == "0:40.0 1:44.0 2:inf"  # seed:N
    assert (dapg["n_eval_median"], float(dapg["final_success_mean"])) == ("45.0", pytest.approx(0.4))  # 41, 45, ∞
    assert float(dapg["hours_median"]) == pytest.approx(44 * 200 * 200 * 0.01 / 3600)
    npg = rows["door", "npg", "shaped"]
    assert (npg["n_median"], float(npg["hours_median"])) == ("148.0", pytest.approx(148 * 400 / 3600))
    assert float(rows["pen", "dapg", "sparse"]["hours_median"]) == pytest.approx(30 * 200 * 100 * 0.01 / 3600)
    hammer = rows["hammer", "npg", "sparse"]
    assert (hammer["seeds"], hammer["in_progress"], hammer["n_median"], hammer["hours_median"]) == ("2", "1", "inf",
                                                                                                  "inf")
    md = (out / "table1.md").read_text()
    assert "| Method | hammer N | hammer Hours | door N | door Hours | pen N | pen Hours |" in md
    assert "| DAPG (sp) | – | – | 44 (40–∞) | 4.89 | 30 | 1.67 |" in md
    assert "(the paper counts 2 s per trajectory on every task, pen's 100-step episodes too)" in md  # 30: its 3.33
    assert "| DAPG (sp, expert demos) | – | – | 12 | 1.33 | – | – |" in md
    assert "| NPG (sh) | – | – | 148 (146–150) | 16.44 | – | – |" in md
    assert "| NPG (sp) | ∞ (∞–∞) | ∞ | – | – | – | – |" in md
    # beside each row, the paper's N for the same task, algorithm and reward
    assert (dapg["paper_n"], npg["paper_n"], hammer["paper_n"]) == ("42.0", "146.0", "inf")
    assert "| door | DAPG (sp) | 3 | 0: 40, 1: 44, 2: ∞ | 45 | 0.40 | 0 | 42 |" in md
    assert "| door | DAPG (sp, expert demos) | 1 | 0: 12 | 13 | 0.50 | 0 | – |" in md


def test_a_summary_without_the_mean_policys_n_shows_it_unknown_not_never(tmp_path):
    from dexrl.report.table import median, table_rows

    run = write_run(tmp_path, "door", "dapg", "sparse", 0, n=30, train=[0.5] * 100)
    summary = json.loads((run / "summary.json").read_text())
    del summary["iterations_to_90_eval"]  # optional in a summary written by other tools
    (run / "summary.json").write_text(json.dumps(summary))
    (row,) = table_rows([read_run(run)])
    assert row.n == [30.0] and row.n_eval == [] and np.isnan(median(row.n_eval))  # "–", not ∞


def test_behaviour_cloning_alone_has_no_n_and_both_tables_list_methods_in_one_order(tmp_path):
    from dexrl.report.table import table_rows, to_markdown

    bc = write_run(tmp_path, "door", "bc", "shaped", 0, evals=[1.0], final_success=1.0)
    config = json.loads((bc / "config.json").read_text())
    (bc / "config.json").write_text(json.dumps({**config, "algo": {"name": "bc", "rl": False}}))
    summary = json.loads((bc / "summary.json").read_text())
    (bc / "summary.json").write_text(json.dumps({**summary, "iterations": 0}))  # as dexrl writes it for BC
    for algo, reward, n in (("ddpg", "shaped", None), ("npg", "shaped", 146), ("dapg", "sparse", 40)):
        write_run(tmp_path, "door", algo, reward, 0, n=n)
    rows = table_rows([read_run(run) for run in sorted(tmp_path.glob("*/seed0"))])
    bc_row = next(r for r in rows if r.algo == "bc")
    assert bc_row.seeds == [0] and bc_row.n == bc_row.n_eval == bc_row.hours == [] and bc_row.final_success == [1.0]
    md = to_markdown(rows)
    assert "| BC (sh) | – | – |" in md  # not ∞: it made no RL iteration
    assert "| door | BC (sh) | 1 | – | – | 1.00 | 0 | – |" in md
    first, second = md.split("| Task | Method |")
    order = ["DAPG (sp)", "NPG (sh)", "BC (sh)", "DDPG (sh)"]
    assert [line.split(" | ")[0][2:] for line in first.splitlines() if line.startswith("| ") and "N |" not in line] \
        == order
    assert [line.split(" | ")[1] for line in second.splitlines()[2:]] == order
    write_report([tmp_path], tmp_path / "report")
    html = (tmp_path / "report" / "report.html").read_text()
    assert re.search(r"<tr><td>BC \(sh\)</td><td>door</td><td>0</td><td><span class=\"finished\">finished</span></td>"
                     r"<td>0 / 0</td><td>–</td>", html)  # its run's N too


def test_each_seeds_n_stays_with_its_seed_beside_a_run_without_rl_iterations(tmp_path):
    """A run of the same method that made no RL iteration (iterations=0: BC alone) has no N: the seeds after
    it keep their own."""
    from dexrl.report.table import table_rows, to_csv, to_markdown

    cloned = write_run(tmp_path, "door", "dapg", "sparse", 0, n=None)
    for name in ("config.json", "summary.json"):  # planned and made
        written = json.loads((cloned / name).read_text())
        (cloned / name).write_text(json.dumps({**written, "iterations": 0}))
    write_run(tmp_path, "door", "dapg", "sparse", 1, n=40)
    write_run(tmp_path, "door", "dapg", "sparse", 2, n=None)
    (row,) = table_rows([read_run(run) for run in sorted(tmp_path.glob("*/seed*"))])
    assert row.seeds == [0, 1, 2] and row.n_by_seed == [(1, 40.0), (2, math.inf)]
    assert "| door | DAPG (sp) | 3 | 1: 40, 2: ∞ |" in to_markdown([row])
    assert to_csv([row]).splitlines()[1].split(",")[10] == "1:40.0 2:inf"


def test_a_run_read_from_hydras_config_for_want_of_its_own_says_so(tmp_path):
    run = write_run(tmp_path, "door", "dapg", "sparse", 0, n=30)
    (run / ".hydra").mkdir()
    (run / ".hydra" / "config.yaml").write_text("task: {name: door}\nalgo: {name: dapg, bc_epochs: 2}\n"
                                                "reward: {type: sparse}\nseed: 0\n")
    (run / "config.json").write_text('{"task": {"name": "do')  # cut short
    read = read_run(run)
    assert read.config["algo"]["bc_epochs"] == 2 and read.warnings == [
        "config: config.json is unreadable (Unterminated string starting at: line 1 column 19 (char 18)); "
        "its settings are read from .hydra/config.yaml"]
    (run / "config.json").unlink()
    assert read_run(run).warnings == ["config: no config.json; its settings are read from .hydra/config.yaml"]


def test_a_run_without_a_readable_config_is_labelled_config_unknown_not_with_the_defaults(tmp_path):
    """Its summary names the method; its settings are unknown, so it is a row of its own, said so."""
    for seed, algo_config in ((0, {"step_size": 0.2}), (1, {"step_size": 0.1})):
        write_run(tmp_path, "door", "dapg", "sparse", seed, n=30, algo_config=algo_config.items())
    lost = write_run(tmp_path, "door", "dapg", "sparse", 2, n=40)
    (lost / "config.json").unlink()
    runs = [read_run(r) for r in sorted((tmp_path / "door-dapg-sparse").iterdir())]
    label_variants(runs)
    assert [r.variant for r in runs] == ["algo.step_size=0.2", "algo.step_size=0.1", "config unknown"]
    assert runs[2].warnings == ["config: no config.json or .hydra/config.yaml"]


def test_curves_with_nan_values_leave_gaps_without_numpy_warnings(tmp_path):
    write_run(tmp_path, "door", "dapg", "sparse", 0, train=[float("nan"), 0.5])
    write_run(tmp_path, "door", "dapg", "sparse", 1, train=[float("nan"), 0.7])
    runs = [read_run(r) for r in sorted((tmp_path / "door-dapg-sparse").iterdir())]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        curve = band(runs, "train/success_rate")
    assert np.isnan(curve.mean[0]) and curve.mean[1] == pytest.approx(0.6) and curve.high[1] == 0.7


def test_a_metric_line_without_its_newline_is_cut_off_however_it_reads(tmp_path):
    """A run writing "37,0.95\\n" can be read as "37,0.9" (or a crash leave that): a last line without its
    newline is not a value, whether it parses or not; blank lines are no lines."""
    from dexrl.report.scalars import read_scalars

    path = tmp_path / "success_rate.csv"
    for text, expected in (("1,0.5\n\n2,0.9", ({1: 0.5}, 1)), ("1,0.5\n2,0.9\n", ({1: 0.5, 2: 0.9}, 0)),
                           ("1,0.5\nx,1\n2,", ({1: 0.5}, 2)), ("", ({}, 0))):
        path.write_text(text)
        assert read_scalars(path) == expected, text


def test_broken_failed_and_running_runs_are_reported_not_fatal(report):
    result, out = report
    reasons = {s.path.parts[-2]: s.reason for s in result.skipped}
    assert reasons["hammer-npg-sparse"].startswith("summary.json is not valid JSON")
    assert reasons["hammer-dapg-sparse"] == "failed: demo file /nowhere does not exist"
    assert reasons["door-dapg-sparse"].startswith("never started: no config.json, metrics or checkpoints")
    assert reasons["relocate-dapg-sparse"].startswith(".hydra/config.yaml is unreadable")
    (running,) = [r for r in result.runs if not r.finished]
    assert (running.task, running.seed, running.iterations_done, running.iterations_planned) == ("hammer", 3, 3, 100)
    assert running.warnings == ["train/success_rate.csv: 1 malformed line(s) ignored"]
    hammer = bands_by_task(result.runs, "train/success_rate", "iterations")["hammer"]
    # two finished after one iteration, one running at its third: iterations 2 and 3 are its own
    assert hammer["npg", "sparse", "human", ""].label() == "3 seeds (1 running; dashed: fewer)"
    html = (out / "report.html").read_text()
    assert html.count('<span class="in-progress">in progress</span>') == 1
    for reason in reasons.values():
        assert reason.split(" (")[0] in html


def test_a_run_whose_trainer_is_gone_is_shown_as_interrupted(tmp_path):
    """No summary yet: in progress while a process holds its run.lock, interrupted once none does (the
    OS lets go of it when the trainer dies, even on SIGKILL); without run.lock (older dexrl) it cannot tell."""
    run = write_run(tmp_path / "runs", "door", "dapg", "sparse", 0, train=[0.1, 0.2], finished=False)
    done = write_run(tmp_path / "runs", "door", "dapg", "sparse", 1, n=2, train=[0.5, 0.95])
    claim_run_folder(done).close()
    assert not read_run(run).interrupted and not read_run(done).interrupted
    trainer = claim_run_folder(run)
    assert not read_run(run).interrupted
    trainer.close()
    assert read_run(run).interrupted and not read_run(done).interrupted
    write_report([tmp_path / "runs"], tmp_path / "out")
    html = (tmp_path / "out" / "report.html").read_text()
    assert '<span class="in-progress">interrupted</span>' in html and "resume=true continues it" in html
    assert "2 runs (1 finished, 0 in progress, 1 interrupted)" in html


def test_videos_that_vanish_or_dangle_and_odd_yaml_values_do_not_stop_the_report(tmp_path):
    run = write_run(tmp_path / "runs", "door", "dapg", "sparse", 0, n=2, train=[0.5, 0.95])
    (run / "video_0.mp4").symlink_to(tmp_path / "nowhere.mp4")
    (run / "config.json").unlink()  # the composed config only, with a value YAML reads as a date
    (run / ".hydra").mkdir()
    (run / ".hydra" / "config.yaml").write_text("task: {name: door, note: 2024-01-01}\nalgo: {name: dapg}\n"
                                                "reward: {type: sparse}\nseed: 0\n")
    result = write_report([tmp_path / "runs"], tmp_path / "out")
    assert [r.videos for r in result.runs] == [[]] and not result.skipped
    assert "2024-01-01" in (tmp_path / "out" / "report.html").read_text()
    assert "nowhere.mp4 is unreadable (" in _video(tmp_path / "nowhere.mp4")  # removed after the folder was read


def test_runs_with_malformed_values_are_skipped_with_the_reason(tmp_path):
    """Wrong types where the report needs numbers, names or mappings: each run skipped, the report written."""
    def malformed(seed, summary=(), config=()):
        run = write_run(tmp_path / "runs", "door", "dapg", "sparse", seed, n=40, train=[0.95])
        for name, changes in (("summary.json", summary), ("config.json", config)):
            data = json.loads((run / name).read_text())
            (run / name).write_text(json.dumps({**data, **dict(changes)}))
        return run

    cases = {
        malformed(0, summary=[("iterations_to_90_eval", "abc")]): "summary.json lacks iterations_to_90_eval",
        malformed(1, summary=[("seed", [1])]): "its seed=[1] is not a name (seed: an integer >= 0)",
        malformed(2, summary=[("seed", "two")]): "its seed='two' is not a name",
        malformed(3, config=[("task", ["door"])]): "its config's task is not a mapping",
        malformed(4, config=[("demos", "human")]): "its config's demos is not a mapping",
        malformed(5, summary=[("task", 5)]): "its task=5 is not a name",
    }
    write_run(tmp_path / "runs", "door", "dapg", "sparse", 6, n=40, train=[0.95])  # a good one beside them
    result = write_report([tmp_path / "runs"], tmp_path / "report")
    reasons = {s.path: s.reason for s in result.skipped}
    assert set(reasons) == set(cases)
    for path, reason in cases.items():
        assert reasons[path].startswith(reason), reasons[path]
    assert [r.seed for r in result.runs] == [6] and (tmp_path / "report" / "report.html").is_file()


def test_a_run_resumed_for_more_iterations_is_in_progress_not_finished(tmp_path):
    """resume=true iterations=150 on a run that ended at 100 rewrites config.json; until it ends again its
    summary.json is the earlier end's, and the report must not count that as the run's N."""
    run = write_run(tmp_path, "door", "dapg", "sparse", 0, n=None, train=[0.5] * 120)
    config = json.loads((run / "config.json").read_text())
    assert read_run(run).finished
    (run / "config.json").write_text(json.dumps({**config, "iterations": 150}))
    resumed = read_run(run)
    assert not resumed.finished
    assert (resumed.iterations_done, resumed.iterations_planned) == (120, 150)
    (run / "error.txt").write_text("the update broke\n\nTraceback ...")  # the resumed run failed in a sweep
    assert read_run(run) == Skipped(run, "failed: the update broke")


def test_curves_are_the_mean_and_spread_over_seeds(sweep):
    runs = [read_run(sweep / "door-dapg-sparse" / f"seed{k}") for k in range(3)]
    b = band(runs, "train/success_rate")
    np.testing.assert_allclose(b.x, [1, 2])
    np.testing.assert_allclose(b.mean, [0.3, 2.0 / 3.0])
    np.testing.assert_allclose(b.low, [0.1, 0.2])
    np.testing.assert_allclose(b.high, [0.5, 0.95])
    # seeds 0 and 1 at 40,000 and 80,000 env steps, seed 2 at 39,000 and 79,000 (0.1, 0.2): each seed
    # interpolated onto the union of those points, within its own range
    by_steps = band(runs, "train/success_rate", "env_steps")
    np.testing.assert_allclose(by_steps.x, [39000, 40000, 79000, 80000])
    at_40k = (0.5, 0.3, 0.1 + 0.1 * 1000 / 40000)
    at_79k = (0.5 + 0.45 * 39000 / 40000, 0.3 + 0.55 * 39000 / 40000, 0.2)
    np.testing.assert_allclose(by_steps.mean, [0.1, np.mean(at_40k), np.mean(at_79k), 0.9])
    np.testing.assert_allclose(by_steps.low, [0.1, min(at_40k), min(at_79k), 0.85])
    np.testing.assert_allclose(by_steps.high, [0.1, max(at_40k), max(at_79k), 0.95])
    evals = band(runs, "eval/success_rate")  # seed 2 logged iteration 0 only
    np.testing.assert_allclose(evals.x, [0, 1, 2])
    np.testing.assert_allclose(evals.mean, [0.0, 0.4, 0.95])


def test_a_curve_over_fewer_seeds_is_dashed_and_its_legend_says_so(tmp_path):
    """A seed extended past the others (or one cut short): its tail is that seed's alone, not the method's mean."""
    runs = [read_run(write_run(tmp_path, "door", "npg", "shaped", 0, train=[0.1, 0.2, 0.3, 0.9])),
            read_run(write_run(tmp_path, "door", "npg", "shaped", 1, train=[0.3, 0.4]))]
    b = band(runs, "train/success_rate")
    assert b.count.tolist() == [2, 2, 1, 1] and b.partial.tolist() == [False, False, True, True]
    assert b.label() == "2 seeds (dashed: fewer)"
    fig = curves_figure(runs, "success_rate", "iterations")
    solid, dashed = fig.axes[0].lines[:2]
    assert solid.get_linestyle() == "-" and dashed.get_linestyle() == "--"
    np.testing.assert_allclose(solid.get_ydata(), [0.2, 0.3, np.nan, np.nan])
    np.testing.assert_allclose(dashed.get_ydata(), [np.nan, 0.3, 0.3, 0.9])  # joined to the solid part
    assert "2 seeds (dashed: fewer)" in fig.axes[-1].get_legend().get_texts()[0].get_text()
    alike = band(runs[:1], "train/success_rate")  # one seed: its whole curve is over all the seeds there are
    assert not alike.partial.any() and alike.label() == "1 seed"
    # a seed that logged nan (a metric with no episode to average) reached the point all the same
    gaps = [read_run(write_run(tmp_path / "nan", "door", "npg", "shaped", k, train=[0.1, v, 0.3], steps=[1, 2, 3]))
            for k, v in enumerate((float("nan"), 0.2))]
    for axis in ("iterations", "env_steps"):
        b = band(gaps, "train/success_rate", axis)
        assert b.count.tolist() == [2, 2, 2] and not b.partial.any() and b.label() == "2 seeds", axis


def test_curves_of_two_methods_with_one_label_are_both_kept(tmp_path):
    """DAPG on the paper's demos and a DAPG variant that reads none share the label "DAPG (sp)"."""
    runs = [read_run(write_run(tmp_path, "door", "dapg", "sparse", 0, train=[0.5])),
            read_run(write_run(tmp_path, "door", "dapg", "sparse", 0, train=[0.1], demos="none",
                               algo_config=[("bc_epochs", 0), ("lam0", 0.0)]))]
    bands = bands_by_task(runs, "train/success_rate", "iterations")["door"]
    assert {k: b.mean.tolist() for k, b in bands.items()} == {("dapg", "sparse", "human", ""): [0.5],
                                                              ("dapg", "sparse", "none", ""): [0.1]}


def test_runs_that_differ_in_a_setting_are_separate_methods_named_by_it(tmp_path):
    """Two step sizes of one algorithm config are two rows (and curves), each labelled by its step size
    alone (not by lam0 or bc_loss, which they share); an older run whose config lacks the setting (written
    before it existed) ran with its default, and is labelled by that."""
    def run(folder, seed, n, step, **extra):
        write_run(tmp_path / folder, "door", "dapg_released", "shaped", seed, n=n, train=[0.5],
                  algo_config=[("lam0", 0.01), *([("step_size", step)] if step else []), *extra.items()])

    run("delta0.1", 0, 74, 0.1, bc_loss="mse")
    run("delta0.1", 1, 66, 0.1, bc_loss="mse")
    run("delta0.2", 0, 41, 0.2, bc_loss="mse")
    run("older", 0, 70, None, bc_loss="mse")  # no step_size in its config: the default, 0.05
    report = write_report([tmp_path], tmp_path / "report")
    rows = {r["variant"]: r for r in csv.DictReader(open(tmp_path / "report" / "table1.csv"))}
    assert {v: (r["seeds"], r["n_per_seed"]) for v, r in rows.items()} == {
        "algo.step_size=0.1": ("2", "0:74.0 1:66.0"), "algo.step_size=0.2": ("1", "0:41.0"),
        "algo.step_size=0.05": ("1", "0:70.0")}
    md = (tmp_path / "report" / "table1.md").read_text()
    assert "| door | DAPG-released (sh, algo.step_size=0.2) | 1 | 0: 41 |" in md
    assert "| door | DAPG-released (sh, algo.step_size=0.1) | 2 | 0: 74, 1: 66 |" in md
    bands = bands_by_task(report.runs, "train/success_rate", "iterations")["door"]
    assert sorted(k[-1] for k in bands) == ["algo.step_size=0.05", "algo.step_size=0.1", "algo.step_size=0.2"]


def test_runs_on_two_demo_files_of_one_name_are_separate_methods(tmp_path):
    """Expert demos made in two ways, both demos=expert: two rows, named by the file, not one pooled row."""
    paths = {0: "data/hammer-expert-v0.hdf5", 1: "data/actuator/hammer-expert-v0.hdf5"}
    for root, (seed, path) in zip(("a", "b"), paths.items()):
        run = write_run(tmp_path / root, "hammer", "dapg", "sparse", seed, n=42 + 14 * seed, train=[0.1],
                        demos="expert")
        config = json.loads((run / "config.json").read_text())
        config["demos"]["path"] = path
        (run / "config.json").write_text(json.dumps(config))
    write_run(tmp_path / "c", "pen", "dapg", "sparse", 0, n=9, train=[0.1], demos="expert")  # another task's file
    report = write_report([tmp_path], tmp_path / "out")
    assert sorted(r.variant for r in report.runs) == ["", *(f"demos.path={p}" for p in sorted(paths.values()))]
    table = (tmp_path / "out" / "table1.md").read_text()
    assert "| 42 |" in table and "| 56 |" in table and "49" not in table


def test_runs_on_demos_made_again_under_one_path_are_separate_methods(tmp_path):
    """A demo file made again between runs: the finished runs' summaries record the demos' digests, which tell
    them apart; runs on the same contents, and one whose summary predates the digest, stay one method."""
    digests = {0: "a" * 64, 1: "a" * 64, 2: "b" * 64, 3: None}
    for seed, digest in digests.items():
        run = write_run(tmp_path, "hammer", "dapg", "sparse", seed, n=40 + seed, train=[0.1], demos="expert")
        summary = json.loads((run / "summary.json").read_text())
        (run / "summary.json").write_text(json.dumps({**summary, "demos_sha256": digest}))
    report = write_report([tmp_path], tmp_path / "out")
    assert sorted((r.seed, r.variant) for r in report.runs) == [
        (0, "demos.sha256=aaaaaaaaaaaa"), (1, "demos.sha256=aaaaaaaaaaaa"), (2, "demos.sha256=bbbbbbbbbbbb"), (3, "")]
    rows = {r["variant"]: r["n_per_seed"] for r in csv.DictReader(open(tmp_path / "out" / "table1.csv"))}
    assert rows == {"demos.sha256=aaaaaaaaaaaa": "0:40.0 1:41.0", "demos.sha256=bbbbbbbbbbbb": "2:42.0", "": "3:43.0"}


def test_ddpg_runs_that_learn_after_rounds_of_other_sizes_are_separate_methods(tmp_path):
    """An off-policy agent learns after each round of num_envs episodes, so num_envs tells DDPG runs apart
    (0 is trajectories_per_iter); an on-policy run samples the same episodes' count in any rounds."""
    def run(algo, seed, num_envs, **algo_config):
        path = write_run(tmp_path / f"{algo}{num_envs}", "door", algo, "shaped", seed, n=None, train=[0.0],
                         algo_config=algo_config.items())
        config = json.loads((path / "config.json").read_text())
        (path / "config.json").write_text(json.dumps({**config, "num_envs": num_envs}))

    run("ddpg", 0, 8, update_to_data=0.1)
    run("ddpg", 1, 8, update_to_data=0.1)
    run("ddpg", 0, 0, update_to_data=0.1)
    run("ddpg", 1, 200, update_to_data=0.1)
    run("npg", 0, 8)
    run("npg", 1, 200)
    write_report([tmp_path], tmp_path / "report")
    rows = {(r["algo"], r["variant"]): r["seeds"] for r in csv.DictReader(open(tmp_path / "report" / "table1.csv"))}
    assert rows == {("ddpg", "num_envs=8"): "2", ("ddpg", "num_envs=200"): "2", ("npg", ""): "2"}


def test_runs_of_other_batch_sizes_are_separate_methods(tmp_path):
    for seed, trajectories in ((0, 200), (1, 200), (0, 100)):
        path = write_run(tmp_path / f"t{trajectories}", "door", "npg", "shaped", seed, n=150, train=[0.0])
        config = json.loads((path / "config.json").read_text())
        (path / "config.json").write_text(json.dumps({**config, "trajectories_per_iter": trajectories}))
    write_report([tmp_path], tmp_path / "report")
    rows = {r["variant"]: r["seeds"] for r in csv.DictReader(open(tmp_path / "report" / "table1.csv"))}
    assert rows == {"trajectories_per_iter=200": "2", "trajectories_per_iter=100": "1"}


def test_a_method_keeps_one_label_on_every_task(tmp_path):
    """Algorithm settings are compared across tasks (relocate's only NPG run is still "step_size=0.05", door's
    other one "0.2"); task settings among one task's runs (pen's horizon is no variant, relocate's mass is)."""
    def run(task, seed, step, **task_config):
        write_run(tmp_path / f"{task}{step}", task, "npg", "shaped", seed, n=10, train=[0.5],
                  algo_config=[("step_size", step)], task_config=[("horizon", 100 if task == "pen" else 200),
                                                                  *task_config.items()])

    run("door", 0, 0.05), run("door", 0, 0.2), run("pen", 0, 0.05)
    run("relocate", 0, 0.05, mass_scale=1.0), run("relocate", 1, 0.05, mass_scale=[0.5, 1.5])
    run("relocate", 2, 0.05, mass_scale=1), run("relocate", 3, 0.05, mass_scale=[0.5, 1.5])  # 1 as typed: 1.0
    write_report([tmp_path], tmp_path / "report")
    rows = csv.DictReader(open(tmp_path / "report" / "table1.csv"))
    assert sorted((r["task"], r["variant"], r["seeds"]) for r in rows) == [
        ("door", "algo.step_size=0.05", "1"), ("door", "algo.step_size=0.2", "1"), ("pen", "algo.step_size=0.05", "1"),
        ("relocate", "algo.step_size=0.05, task.mass_scale=1.0", "2"),
        ("relocate", "algo.step_size=0.05, task.mass_scale=[0.5, 1.5]", "2")]


def test_pngs_are_real_images_of_one_panel_per_task(report):
    result, out = report
    pngs = [p for p in result.files if p.suffix == ".png"]
    assert {p.name for p in pngs} == {f"{m}_vs_{x}.png" for m in ("success_rate", "return")
                                      for x in ("iterations", "env_steps")} - {"return_vs_iterations.png",
                                                                               "return_vs_env_steps.png"}
    tasks = {"iterations": 3, "env_steps": 1}  # door, hammer, pen; only door's runs logged env steps
    legend = {"iterations": 3, "env_steps": 1}  # door: DAPG human and expert demos, NPG; only one logged env steps
    for png in pngs:
        x = png.stem.split("_vs_")[1]
        with Image.open(png) as image:  # two rows of 320 px panels, a 20 px line per legend entry plus one
            assert image.format == "PNG" and image.size == (tasks[x] * 450, 2 * 320 + 20 * (legend[x] + 1))
            assert np.asarray(image.convert("L")).std() > 10


def test_return_curves_are_drawn_from_the_logged_returns(tmp_path):
    for seed, returns in enumerate([(-50.0, 10.0, 300.0), (-40.0, 30.0, 500.0)]):
        run = write_run(tmp_path / "runs", "door", "dapg", "sparse", seed, n=3, train=[0.1, 0.5, 0.95])
        (run / "metrics" / "scalars" / "train" / "return.csv").write_text(
            "".join(f"{i},{r}\n" for i, r in enumerate(returns, 1)))
    runs = [read_run(tmp_path / "runs" / "door-dapg-sparse" / f"seed{k}") for k in (0, 1)]
    b = band(runs, "train/return")
    np.testing.assert_allclose(b.mean, [-45.0, 20.0, 400.0])
    np.testing.assert_allclose(b.low, [-50.0, 10.0, 300.0])
    result = write_report([tmp_path / "runs"], tmp_path / "out")
    assert tmp_path / "out" / "return_vs_iterations.png" in result.files
    with Image.open(tmp_path / "out" / "return_vs_iterations.png") as image:
        assert image.format == "PNG" and image.size == (450, 2 * 320 + 20 * 2)
        assert np.asarray(image.convert("L")).std() > 10


def test_long_legend_labels_wrap_under_their_panel_and_the_figure_grows_to_hold_them(tmp_path):
    """Variants named by three settings make labels of about 70 characters: each wraps onto two lines, and
    the figure is 20 px taller per extra line instead of clipping the legend or squeezing the panel."""
    for seed, (epochs, loss, step) in enumerate([(30, "nll", 0.5), (5, "mse", 0.2)]):
        write_run(tmp_path / "runs", "door", "dapg", "sparse", seed, n=40, train=[0.5, 0.95], evals=[0.0, 1.0],
                  algo_config=[("bc_epochs", epochs), ("bc_loss", loss), ("step_size", step)])
    write_report([tmp_path / "runs"], tmp_path / "out")
    with Image.open(tmp_path / "out" / "success_rate_vs_iterations.png") as image:
        assert image.size == (450, 2 * 320 + 20 * (2 * 2 + 1))


def test_html_is_self_contained_with_configs_a_click_away(report):
    result, out = report
    html = (out / "report.html").read_text()
    assert html.count("<details><summary>config</summary>") == len(result.runs) == 10
    assert html.count('src="data:image/png;base64,') == 2 + 1  # two curve figures, one heatmap
    assert 'src="data:video/mp4;base64,bm90IHJlYWxseSBhIHZpZGVv"' in html
    assert "http://" not in html and "https://" not in html and "<script" not in html
    # Table I as in table1.md, with the paper's N beside each row
    assert "<th>Paper N</th>" in html
    assert html.count("<div>mujoco 4.0.1, torch 2.13.0</div>") == 1  # the one run whose summary names them
    assert "<td>door</td><td>DAPG (sp)</td><td>3</td><td>44 (40–∞)</td><td>4.89</td><td>45</td><td>0</td><td>42</td>" in html


def test_cli_writes_the_report_and_refuses_a_missing_folder(sweep, tmp_path):
    p = report_cli(str(sweep), "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0] == "10 runs (9 finished, 1 in progress, 0 interrupted), 4 skipped, 1 evaluations"
    assert p.stdout.splitlines()[-1] == str(tmp_path / "report.html")
    skipped = [line for line in p.stderr.splitlines() if line.startswith("skipped ")]
    assert len(skipped) == 4 and any(line.endswith("/seed0: failed: demo file /nowhere does not exist")
                                     and "hammer-dapg-sparse" in line for line in skipped)
    missing = report_cli("/nowhere/runs")
    assert missing.returncode == 2 and "dexrl-report: error: not a folder: /nowhere/runs" in missing.stderr
    (tmp_path / "a_file").write_text("")
    blocked = report_cli(str(sweep), "--out", str(tmp_path / "a_file" / "report"))
    assert blocked.returncode == 2 and "Traceback" not in blocked.stderr
    assert (f"dexrl-report: error: --out {tmp_path}/a_file/report: {tmp_path}/a_file is a file, not a folder to "
            "write into") in blocked.stderr
    unwritable = report_cli(str(sweep), "--out", "/sys/report")
    assert unwritable.returncode == 2 and "Traceback" not in unwritable.stderr
    assert re.search(r"dexrl-report: error: --out /sys/report: cannot write into /sys \((Permission denied|"
                     r"Operation not permitted)\)", unwritable.stderr)  # sysfs, even for root
    too_long = report_cli(str(sweep), "--out", "/tmp/" + "x" * 300)  # the OS's own error, one line naming --out
    assert too_long.returncode == 2 and "Traceback" not in too_long.stderr
    assert too_long.stderr.startswith(f"dexrl-report: error: --out /tmp/{'x' * 300}: File name too long")
    (tmp_path / "empty").mkdir()  # e.g. a mistyped folder: no report that looks like one
    empty = report_cli(str(tmp_path / "empty"), "--out", str(tmp_path / "none"))
    assert empty.returncode == 2 and not (tmp_path / "none").exists()
    assert (f"dexrl-report: error: no run folders (with config.json) or dexrl-eval folders (with episodes.json or "
            f"robustness.csv) in {tmp_path}/empty") in empty.stderr


def test_a_seed_found_in_two_folders_is_flagged_on_both(tmp_path):
    """A run folder copied or made again elsewhere: both count as seeds, and both say so."""
    a = write_run(tmp_path / "a", "door", "npg", "shaped", 0, n=140, train=[0.1])
    b = write_run(tmp_path / "b", "door", "npg", "shaped", 0, n=150, train=[0.1])
    write_run(tmp_path / "b", "door", "npg", "shaped", 1, n=160, train=[0.1])
    report = write_report([tmp_path], tmp_path / "out")
    warned = {r.path: r.warnings for r in report.runs}
    assert warned[a] == [f"seed 0 of this method is also in {b}: Table I counts each as a seed"]
    assert warned[b] == [f"seed 0 of this method is also in {a}: Table I counts each as a seed"]
    assert warned[tmp_path / "b" / "door-npg-shaped" / "seed1"] == []
    p = report_cli(str(tmp_path), "--out", str(tmp_path / "out"))
    assert f"warning {a}: seed 0 of this method is also in {b}" in p.stderr


@pytest.mark.parametrize("entry", ["library", "cli"])
def test_the_report_never_imports_the_training_code(sweep, tmp_path, entry):
    """dexrl-report starts in a second, not after loading torch, torchrl, MuJoCo and Hydra."""
    call = {"library": f"from dexrl.report import write_report; write_report([{str(sweep)!r}], {str(tmp_path)!r})",
            "cli": f"from dexrl.cli.report import main; main([{str(sweep)!r}, '--out', {str(tmp_path)!r}])"}[entry]
    code = (f"import sys; {call}; "
            "loaded = [m for m in sys.modules if m.split('.')[0] in ('torch', 'torchrl', 'mujoco', 'hydra') "
            "or m.startswith(('dexrl.envs', 'dexrl.experiment', 'dexrl.algorithms', 'dexrl.cli._hydra'))]; "
            "print(loaded)")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "report.html").is_file()


def test_dexrl_eval_folders_show_their_result_and_name_their_damaged_files(tmp_path):
    """A dexrl-eval folder's episodes.json is shown (without its per-episode list); a damaged episodes.json or
    robustness.csv is a warning on that folder, and a folder with nothing readable is skipped with the reason."""
    good, damaged, empty = (tmp_path / "eval" / name for name in ("good", "damaged", "empty"))
    for folder in (good, damaged, empty):
        folder.mkdir(parents=True)
    result = {"task": "door", "reward": "shaped", "mass_scale": 1.0, "size_scale": 1.0, "policy": "door.pt",
              "episodes": 100, "seed": 0, "success_rate": 0.87, "mean_return": 2345.6,
              "per_episode": [{"episode": 0, "success": True, "return": 2345.6, "length": 200, "goal_steps": 80}]}
    (good / "episodes.json").write_text(json.dumps(result))
    (damaged / "episodes.json").write_text(json.dumps(result))
    (damaged / "robustness.csv").write_text("mass_scale,size_scale\n1,1\n")
    (empty / "episodes.json").write_text("[1, 2]")
    wrong = tmp_path / "eval" / "wrong"  # a success rate that is no fraction: not shown as if it were one
    wrong.mkdir()
    (wrong / "episodes.json").write_text(json.dumps({**result, "success_rate": "x"}))
    earlier = tmp_path / "out" / "success_rate_vs_iterations.png"  # an earlier report's curves, of runs
    earlier.parent.mkdir()
    earlier.write_bytes(b"an earlier report's figure")
    notes = tmp_path / "out" / "notes.png"
    notes.write_bytes(b"a user's")
    report = write_report([tmp_path], tmp_path / "out")
    assert not earlier.exists() and notes.exists()  # no runs here: no curves, and none passing for this report's
    shown = {e.path: e for e in report.evaluations}
    assert shown[good].result == {k: v for k, v in result.items() if k != "per_episode"} and not shown[good].warnings
    (warning,) = shown[damaged].warnings
    assert warning.startswith(f"{damaged / 'robustness.csv'} is not a robustness grid with columns mass_scale, "
                              "size_scale, success_rate")
    assert sorted((s.path, s.reason) for s in report.skipped) == [
        (empty, "episodes.json is unreadable (not a JSON object)"),
        (wrong, "episodes.json is unreadable (its success_rate is not a fraction: 'x')")]
    html = (tmp_path / "out" / "report.html").read_text()
    assert "<td>0.87</td>" in html and "<td>2345.6</td>" in html and "door.pt" in html


def test_runs_and_evaluations_inside_a_run_folder_are_found_each_with_its_own_videos(tmp_path):
    """A run made at a sweep's root, or dexrl-eval written beside its run (hydra.run.dir=<run>/eval): every
    run and evaluation below is found, and a video belongs to the folder that holds it, not to its parents."""
    outer = write_run(tmp_path, "door", "npg", "shaped", 0, n=140, train=[0.1])
    inner = write_run(outer, "door", "npg", "shaped", 1, n=150, train=[0.1])
    evaluation = outer / "eval"
    evaluation.mkdir()
    (evaluation / "episodes.json").write_text(json.dumps({"task": "door", "success_rate": 0.5, "episodes": 2}))
    for folder in (outer, evaluation):
        (folder / "video_0.mp4").write_bytes(b"\0")
    (outer / "checkpoints").mkdir()  # a run's own folders hold no runs
    write_run(outer / "checkpoints", "door", "npg", "shaped", 2, n=160, train=[0.1])
    report = write_report([tmp_path], tmp_path / "out")
    assert sorted(r.path for r in report.runs) == [outer, inner] and not report.skipped
    assert {r.path: r.videos for r in report.runs} == {outer: [outer / "video_0.mp4"], inner: []}
    assert [(e.path, e.videos) for e in report.evaluations] == [(evaluation, [evaluation / "video_0.mp4"])]
    assert "| door | NPG (sh) | 2 | 0: 140, 1: 150 |" in (tmp_path / "out" / "table1.md").read_text()


def test_eleven_methods_get_eleven_colours():
    """Door's panel holds 11 methods; tab10 alone would give the 11th the 1st's colour."""
    methods = [f"m{i}" for i in range(11)]
    assert len(set(method_colors(methods).values())) == 11
    assert len(set(method_colors(methods[:3]).values())) == 3
