"""Stopping a run at the end of an iteration, with a checkpoint there, when the process is told to stop.

A cluster ends a job with SIGTERM (scancel, a time limit, preemption) or warns it first with SIGUSR1 or
SIGUSR2 (`sbatch --signal`; submitit's requeue). Ended at once, a run would lose the iterations since its
last checkpoint. Instead the signal is noted, the iteration in progress finishes and is checkpointed, and
then the signal does what it did before the run began: its default ends the run (RunStopped), a handler
installed earlier (submitit's: requeue the job, exit) is called with it. A second such signal acts at once
(one of another kind leaves the first noted if its action lets the run go on: submitit ignores SIGTERM),
and so does the first if the iteration has not ended GRACE_S after it (submitit's warning comes 120 s
before the time limit: its requeue must still happen).
Signals ignored on purpose (SIG_IGN, e.g. under nohup) stay ignored; outside the main thread nothing
changes (Python delivers signals there only).
"""

import logging
import os
import signal
import threading
from typing import Callable, Optional

LOGGER = logging.getLogger(__name__)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2)
GRACE_S = 90.0  # the longest a noted signal waits for the iteration's end


class RunStopped(BaseException):
    """The run was stopped by a signal (a BaseException, like KeyboardInterrupt: not an error of the run).
    at_once: a second signal stopped it mid-iteration; otherwise its last iteration is checkpointed."""

    def __init__(self, signum: int, at_once: bool = False):
        self.signum, self.at_once = signum, at_once
        super().__init__(signal.Signals(signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # the shell's code for a process ended by that signal


class StopOnSignal:
    """`with StopOnSignal() as stop:` ... at each safe point: `if stop.pending: <checkpoint>; stop.act()`."""

    def __init__(self, signals: tuple = STOP_SIGNALS, grace_s: float = GRACE_S):
        self.signals, self.grace_s = signals, grace_s
        self.pending: Optional[int] = None  # the signal noted, not yet acted on
        self._previous: dict[int, Callable] = {}
        self._deadline: Optional[threading.Timer] = None  # sends the noted signal again after grace_s

    def __enter__(self) -> "StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for signum in self.signals:
                previous = signal.getsignal(signum)
                if previous in (signal.SIG_IGN, None):  # ignored on purpose, or a handler set outside Python
                    continue
                self._previous[signum] = previous
                signal.signal(signum, self._note)
        return self

    def __exit__(self, *exc) -> None:
        self._cancel_deadline()
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()

    def _note(self, signum: int, frame) -> None:
        if self.pending is not None:  # a second signal: at once; another kind leaves the first one noted
            if signum == self.pending:
                self._cancel_deadline()
                self.pending = None
            self._act(signum, frame, at_once=True)
            return
        self.pending = signum
        self._deadline = threading.Timer(self.grace_s, os.kill, (os.getpid(), signum))
        self._deadline.daemon = True
        self._deadline.start()
        LOGGER.warning("%s: the run stops at the end of this iteration, with a checkpoint (at once if that "
                       "takes over %.0f s or the signal comes again)", signal.Signals(signum).name, self.grace_s)

    def act(self) -> None:
        """After the checkpoint: what the noted signal did before the run, if any was noted. Its default
        ends the run (RunStopped); an earlier handler is called, and training goes on if it returns."""
        if self.pending is not None:
            self._cancel_deadline()
            signum, self.pending = self.pending, None
            self._act(signum, None, at_once=False)

    def _cancel_deadline(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    def _act(self, signum: int, frame, at_once: bool) -> None:
        previous = self._previous.get(signum, signal.SIG_DFL)
        if not callable(previous):  # SIG_DFL: these signals' default ends the process
            raise RunStopped(signum, at_once)
        LOGGER.warning("%s: calling the handler installed before the run", signal.Signals(signum).name)
        previous(signum, frame)
