"""Table I: iterations N to 90 % success and robot hours, per task x algorithm x reward, over seeds.

N is each finished run's iterations_to_90 (the first iteration whose own sampled
trajectories succeed at least 90 % of the time), ∞ if it never got there, – for
a run that made no RL iteration (behaviour cloning alone); a method's N is the
median over its seeds, with the spread min–max. Robot hours
are N x trajectories_per_iter x horizon x 0.01 s / 3600 (0.01 s: one control
step, frame skip 5 of 2 ms).
"""

import csv
import io
import math
import statistics
from dataclasses import dataclass, field

from ..config import PAPER_DEMOS
from .runs import Run

STEP_SECONDS = 0.01
TASK_ORDER = ("relocate", "hammer", "door", "pen")  # the paper's rows
ALGO_LABELS = {"dapg": "DAPG", "dapg_released": "DAPG-released", "dapg_tuned": "DAPG-tuned", "npg": "NPG", "bc": "BC",
               "bc_rl": "BC+RL", "ddpg": "DDPG", "ddpgfd": "DDPGfD"}
# the paper's Table I, (task, algo, reward) -> N (inf: never); its RL is NPG
PAPER_N = {
    ("relocate", "dapg", "sparse"): 52, ("relocate", "npg", "shaped"): 880, ("relocate", "npg", "sparse"): math.inf,
    ("hammer", "dapg", "sparse"): 55, ("hammer", "npg", "shaped"): 448, ("hammer", "npg", "sparse"): math.inf,
    ("door", "dapg", "sparse"): 42, ("door", "npg", "shaped"): 146, ("door", "npg", "sparse"): math.inf,
    ("pen", "dapg", "sparse"): 30, ("pen", "npg", "shaped"): 864, ("pen", "npg", "sparse"): 2900,
}
REWARD_LABELS = {"sparse": "sp", "shaped": "sh"}
CSV_COLUMNS = ("task", "algo", "reward", "demos", "variant", "seeds", "in_progress", "n_median", "n_min", "n_max",
               "n_per_seed", "hours_median", "n_eval_median", "final_success_mean", "paper_n")


HOURS = ("N × trajectories × horizon × 0.01 s / 3600 (the paper counts 2 s per trajectory on every task, "
         "pen's 100-step episodes too)")


def method_label(algo: str, reward: str, demos: str = "human", variant: str = "") -> str:
    """The paper's names: "DAPG (sp)", "NPG (sh)"; "DAPG (sp, expert demos)" for demos other than the paper's;
    "DAPG (sh, algo.step_size=0.2)" for a variant (runs.label_variants)."""
    extra = ("" if demos in PAPER_DEMOS else f", {demos} demos") + (f", {variant}" if variant else "")
    return f"{ALGO_LABELS.get(algo, algo)} ({REWARD_LABELS.get(reward, reward)}{extra})"


def robot_hours(n: float, trajectories_per_iter: int, horizon: int) -> float:
    return n * trajectories_per_iter * horizon * STEP_SECONDS / 3600


def _n(value) -> float:
    return math.inf if value is None else float(value)


def run_n(summary: dict) -> float:
    """A finished run's N: ∞ if it never got there, nan (shown –) if it made no RL iteration (BC alone)."""
    return math.nan if summary.get("iterations") == 0 else _n(summary["iterations_to_90"])


def median(values: list[float]) -> float:
    """The median (∞ counts as a value), nan for none."""
    return statistics.median(values) if values else math.nan


@dataclass
class Row:
    task: str
    algo: str
    reward: str
    demos: str
    variant: str = ""
    seeds: list[int] = field(default_factory=list)  # finished runs
    n_by_seed: list[tuple[int, float]] = field(default_factory=list)  # (seed, N) of those with RL iterations
    n_eval: list[float] = field(default_factory=list)  # the same for the mean-policy evaluations
    hours: list[float] = field(default_factory=list)
    final_success: list[float] = field(default_factory=list)
    in_progress: int = 0

    @property
    def n(self) -> list[float]:
        """N per seed (inf: never), of the finished runs that made RL iterations."""
        return [n for _, n in self.n_by_seed]

    @property
    def method(self) -> str:
        return method_label(self.algo, self.reward, self.demos, self.variant)

    @property
    def paper_demos(self) -> bool:
        """The paper's human demonstrations, or none."""
        return self.demos in PAPER_DEMOS

    @property
    def paper_n(self) -> float:
        """The paper's N for this task, algorithm and reward (with the paper's demos); nan where it has none."""
        if not self.paper_demos:
            return math.nan
        return PAPER_N.get((self.task, self.algo, self.reward), math.nan)


def table_rows(runs: list[Run]) -> list[Row]:
    """One row per task x algo x reward x demos (x variant), in the paper's task order."""
    rows: dict[tuple, Row] = {}
    for run in sorted(runs, key=lambda r: r.seed):
        row = rows.setdefault(run.key, Row(*run.key))
        if not run.finished:
            row.in_progress += 1
            continue
        s = run.summary
        row.seeds.append(run.seed)
        if isinstance(s.get("final_success_rate"), (int, float)):
            row.final_success.append(float(s["final_success_rate"]))
        if math.isnan(run_n(s)):  # BC alone: no RL iteration, so no N (not ∞: it did not try)
            continue
        row.n_by_seed.append((run.seed, run_n(s)))
        if "iterations_to_90_eval" in s:  # null: never; absent (a summary not from dexrl): not known
            row.n_eval.append(_n(s["iterations_to_90_eval"]))
        row.hours.append(robot_hours(row.n[-1], s["trajectories_per_iter"], s["horizon"]))
    order = {t: i for i, t in enumerate(TASK_ORDER)}
    return sorted(rows.values(), key=lambda r: (order.get(r.task, len(order)), r.task, *method_order(r)))


def method_order(row: "Row") -> tuple:
    """Methods in ALGO_LABELS' order (DAPG's, NPG, BC, BC+RL, DDPG, DDPGfD), the paper's demos first."""
    algos = list(ALGO_LABELS)
    position = algos.index(row.algo) if row.algo in algos else len(algos)
    return position, row.algo, row.reward, not row.paper_demos, row.demos, row.variant


def fmt(x: float, digits: int = 0) -> str:
    """∞, – (no value), or the number (a whole number without decimals)."""
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.0f}" if digits == 0 and x == int(x) else f"{x:.{max(digits, 1)}f}"


def n_cell(row: Row) -> str:
    """Median (min–max) over seeds: "42 (39–45)"; one seed: "42"."""
    if not row.n:
        return "–"
    spread = f" ({fmt(min(row.n))}–{fmt(max(row.n))})" if len(row.n) > 1 else ""
    return fmt(median(row.n)) + spread


def to_markdown(rows: list[Row]) -> str:
    """Table I with one line per method and an N and Hours column per task (the paper's table, transposed:
    a sweep of many variants stays readable), then one line per task x method with each seed's N."""
    methods = sorted({(*method_order(r), r.method) for r in rows})
    tasks = list(dict.fromkeys(r.task for r in rows))
    cell = {(r.task, r.algo, r.reward, r.demos, r.variant): r for r in rows}  # not by label: labels may coincide
    lines = ["# Table I: iterations N to 90 % success and robot hours", "",
             "N: median over seeds (min–max) of the first iteration whose sampled trajectories succeed at least "
             "90 % of the time; ∞: never; –: no RL iteration (BC alone). "
             f"Hours: {HOURS}. In progress: runs not finished, still running "
             "or interrupted (resume=true continues those).", ""]
    header = ["Method"] + [f"{task} {col}" for task in tasks for col in ("N", "Hours")]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, algo, reward, _, demos, variant, method in methods:
        cells = [method]
        for task in tasks:
            r = cell.get((task, algo, reward, demos, variant))
            cells += [n_cell(r), fmt(median(r.hours), 2)] if r else ["–", "–"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| Task | Method | Seeds | N per seed | N (mean policy) | Final success | In progress | Paper N |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        per_seed = ", ".join(f"{s}: {fmt(n)}" for s, n in r.n_by_seed) or "–"
        success = fmt(statistics.fmean(r.final_success), 2) if r.final_success else "–"
        lines.append(f"| {r.task} | {r.method} | {len(r.seeds)} | {per_seed} | {fmt(median(r.n_eval))} "
                     f"| {success} | {r.in_progress} | {fmt(r.paper_n)} |")
    return "\n".join(lines) + "\n"


def to_csv(rows: list[Row]) -> str:
    """One line per row; inf where N is ∞, empty where there is no finished run; n_per_seed as seed:N."""
    def num(x: float) -> str:
        if math.isnan(x):
            return ""
        return "inf" if math.isinf(x) else repr(float(x))

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow([r.task, r.algo, r.reward, r.demos, r.variant, len(r.seeds), r.in_progress,
                         num(median(r.n)), num(min(r.n, default=math.nan)), num(max(r.n, default=math.nan)),
                         " ".join(f"{s}:{num(n)}" for s, n in r.n_by_seed), num(median(r.hours)), num(median(r.n_eval)),
                         num(statistics.fmean(r.final_success)) if r.final_success else "", num(r.paper_n)])
    return buffer.getvalue()
