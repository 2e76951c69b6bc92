"""Told to stop (SIGTERM, SLURM's warning signals), a run finishes its iteration, checkpoints it, then stops."""

import os
import signal
import threading
import time

import pytest
from shared_data import needs_shared
from test_experiment import TINY, composed

from dexrl.experiment import Experiment, RunStopped
from dexrl.experiment.experiment import claim_run_folder
from dexrl.experiment.stop import STOP_SIGNALS, StopOnSignal


@pytest.fixture(autouse=True)
def restore_handlers():
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    yield
    for s, handler in before.items():
        signal.signal(s, handler)


def nothing():
    pass


def test_a_signal_waits_for_the_safe_point_checkpoints_there_then_ends_the_run():
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    saved = []
    with StopOnSignal() as stop:
        stop.safe_point(lambda: saved.append("due"))
        stop.safe_point(lambda: saved.append("not due"), due=False)
        os.kill(os.getpid(), signal.SIGTERM)  # the default would end this process here
        assert stop.pending == signal.SIGTERM and saved == ["due"]
        with pytest.raises(RunStopped) as stopped:
            stop.safe_point(lambda: saved.append("the stop's"), due=False)
    assert saved == ["due", "the stop's"]
    assert (stopped.value.signum, stopped.value.at_once, stopped.value.exit_code) == (signal.SIGTERM, False, 143)
    assert str(stopped.value) == "SIGTERM" and stop.pending is None and stop.acted == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # given back


def test_a_signal_during_the_checkpoint_waits_for_the_next_safe_point():
    with StopOnSignal() as stop:
        stop.safe_point(lambda: os.kill(os.getpid(), signal.SIGTERM))
        assert stop.pending == signal.SIGTERM  # not acted on: the iteration it ends is not this one
        with pytest.raises(RunStopped):
            stop.safe_point(nothing, due=False)


def test_a_second_signal_stops_at_once():
    with StopOnSignal():
        os.kill(os.getpid(), signal.SIGUSR1)
        with pytest.raises(RunStopped) as stopped:
            os.kill(os.getpid(), signal.SIGUSR1)
    assert (stopped.value.signum, stopped.value.at_once, stopped.value.exit_code) == (signal.SIGUSR1, True, 138)


def test_an_earlier_handler_is_called_at_the_safe_point_and_may_let_training_go_on():
    calls = []
    signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append(signum))
    earlier = signal.getsignal(signal.SIGUSR2)
    with StopOnSignal() as stop:
        os.kill(os.getpid(), signal.SIGUSR2)
        assert calls == [] and stop.pending == signal.SIGUSR2
        stop.safe_point(nothing, due=False)  # the handler returns: nothing stops
        assert calls == [signal.SIGUSR2] and stop.pending is None and stop.acted is None
        stop.safe_point(nothing, due=False)
        assert calls == [signal.SIGUSR2]
    assert signal.getsignal(signal.SIGUSR2) is earlier


def test_a_signal_noted_when_no_safe_point_follows_is_handed_on_as_the_block_ends():
    calls = []
    signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append(signum))
    with StopOnSignal():
        os.kill(os.getpid(), signal.SIGUSR2)
        assert calls == []
    assert calls == [signal.SIGUSR2]


def test_a_signal_of_another_kind_acts_at_once_and_leaves_the_first_noted():
    calls = []
    signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append("requeue"))
    signal.signal(signal.SIGTERM, lambda signum, frame: calls.append("bypass"))  # submitit ignores SIGTERM
    with StopOnSignal() as stop:
        os.kill(os.getpid(), signal.SIGUSR2)
        os.kill(os.getpid(), signal.SIGTERM)
        assert calls == ["bypass"] and stop.pending == signal.SIGUSR2
        stop.safe_point(nothing, due=False)
    assert calls == ["bypass", "requeue"]


def test_an_iteration_that_outlasts_the_grace_is_stopped_at_once():
    calls = []
    signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append(signum))
    with StopOnSignal(grace_s=0.2) as stop:
        os.kill(os.getpid(), signal.SIGUSR2)
        deadline = time.monotonic() + 30
        while not calls and time.monotonic() < deadline:
            time.sleep(0.01)  # an iteration in progress
        assert calls == [signal.SIGUSR2] and stop.pending is None  # submitit's requeue ran in time
        stop.safe_point(nothing, due=False)
    assert calls == [signal.SIGUSR2]
    with StopOnSignal(grace_s=0.2) as stop:  # a safe point in time: the signal is not sent again
        os.kill(os.getpid(), signal.SIGUSR2)
        stop.safe_point(nothing, due=False)
        time.sleep(0.5)
    assert calls == [signal.SIGUSR2] * 2


def test_ignored_signals_stay_ignored_and_other_threads_change_nothing():
    signal.signal(signal.SIGUSR1, signal.SIG_IGN)
    before = signal.getsignal(signal.SIGTERM)
    with StopOnSignal():
        assert signal.getsignal(signal.SIGUSR1) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before
    seen = []
    thread = threading.Thread(target=lambda: seen.append(StopOnSignal().__enter__()._previous))
    thread.start()
    thread.join()
    assert seen == [{}]


def run_cut_by(tmp_path, signum, at_iteration, *overrides):
    """A tiny NPG run (checkpoints due at 0 and 4 only) that sends itself signum during the update of
    at_iteration."""
    run = Experiment(composed("algo=npg", "iterations=4", "checkpoint_every=100", *TINY, *overrides),
                     tmp_path / "cut")
    update = run.agent.update

    def update_then_signal(batch):
        if run.iteration == at_iteration:
            os.kill(os.getpid(), signum)
        return update(batch)

    run.agent.update = update_then_signal
    return run


@needs_shared
def test_a_run_told_to_stop_checkpoints_its_iteration_and_resumes_from_it(tmp_path, monkeypatch):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    cut = run_cut_by(tmp_path, signal.SIGTERM, 2, "wandb=true")
    wandb_run, calls = cut.log.wandb.experiment, []
    finish = wandb_run.finish
    monkeypatch.setattr(wandb_run, "mark_preempting", lambda: calls.append("preempting"))
    monkeypatch.setattr(wandb_run, "finish", lambda exit_code: (calls.append(exit_code), finish(exit_code)))
    with pytest.raises(RunStopped):
        cut.run()
    assert calls == ["preempting", 1]  # W&B: preempted, and not finished
    checkpoints = sorted(p.name for p in (tmp_path / "cut" / "checkpoints").iterdir())
    assert checkpoints == ["iter_000000.pt", "iter_000002.pt"]  # 2 was not due: the stop wrote it
    assert not (tmp_path / "cut" / "summary.json").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    claim_run_folder(tmp_path / "cut").close()  # released
    resumed = Experiment(composed("algo=npg", "iterations=4", "checkpoint_every=100", *TINY, "wandb=true",
                                  "resume=true"), tmp_path / "cut")
    assert resumed.iteration == 2
    assert resumed.run()["iterations"] == 4
    rows = (tmp_path / "cut" / "metrics" / "scalars" / "train" / "success_rate.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows] == [1, 2, 3, 4]  # each iteration logged once


@needs_shared
def test_submitits_requeue_handler_runs_after_the_checkpoint_of_the_iteration(tmp_path, monkeypatch):
    """submitit handles SIGUSR2 by requeueing the job and exiting: dexrl lets it, once the iteration is saved."""
    saved_when_called = []

    def requeue_and_exit(signum, frame):
        saved_when_called.append(sorted(p.name for p in (tmp_path / "cut" / "checkpoints").iterdir()))
        raise SystemExit(-1)

    signal.signal(signal.SIGUSR2, requeue_and_exit)
    run, closed = run_cut_by(tmp_path, signal.SIGUSR2, 1), []
    close = run.log.close
    monkeypatch.setattr(run.log, "close", lambda failed, preempted: (closed.append((failed, preempted)),
                                                                     close(failed, preempted)))
    with pytest.raises(SystemExit):
        run.run()
    assert saved_when_called == [["iter_000000.pt", "iter_000001.pt"]]
    assert closed == [(False, True)]  # its logs closed as preempted, not failed
    assert signal.getsignal(signal.SIGUSR2) is requeue_and_exit

