"""Stopping a run at the end of an iteration, with a checkpoint there, when the process is told to stop.

A cluster ends a job with SIGTERM (scancel, a time limit, preemption) or warns it first with SIGUSR1 or
SIGUSR2 (`sbatch --signal`; submitit's requeue). Ended at once, a run would lose the iterations since its
last checkpoint. Instead the signal is noted, the iteration in progress finishes and is checkpointed, and
then the signal does what it did before the run began: its default ends the run (RunStopped), a handler
installed earlier (submitit's: requeue the job, exit) is called with it. A second such signal acts at once
(one of another kind leaves the first noted if its action lets the run go on: submitit ignores SIGTERM, so
a SIGUSR2 right after a SIGTERM, a preemption as submitit models it, requeues at once: the time left before
the kill is unknown), and so does the first if the iteration has not ended GRACE_S after it (submitit's
warning comes 120 s before the time limit: its requeue must still happen). A signal noted as the run ends,
with no safe point left, is sent again once the earlier handlers are back.
Signals ignored on purpose (SIG_IGN, e.g. by `trap '' TERM` in the shell that started the run) stay
ignored; outside the main thread nothing changes (Python delivers signals there only).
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
    """`with StopOnSignal() as stop:` ... at each safe point: `stop.safe_point(checkpoint, due)`."""

    def __init__(self, signals: tuple = STOP_SIGNALS, grace_s: float = GRACE_S):
        self.signals, self.grace_s = signals, grace_s
        self.pending: Optional[int] = None  # the signal noted, not yet acted on
        self.acted: Optional[int] = None  # the signal whose action ended the run (RunStopped, submitit's exit)
        self._previous: dict[int, Callable] = {}
        self._deadline: Optional[threading.Timer] = None  # sends the noted signal again after grace_s
        self._closing = False

    def __enter__(self) -> "StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for signum in self.signals:
                previous = signal.getsignal(signum)
                if previous in (signal.SIG_IGN, None):  # ignored on purpose, or a handler set outside Python
                    continue
                self._previous[signum] = previous
                signal.signal(signum, self._note)
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self._closing = True
        self._cancel_deadline()  # its signal, if it was sent already, reaches _note here
        late = self.pending
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()
        if late is not None and exc_type is None:  # came as the block ended: what it would have done before
            os.kill(os.getpid(), late)

    def _note(self, signum: int, frame) -> None:
        if self._closing:  # no more safe points: __exit__ hands it on
            self.pending = signum
            return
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

    def safe_point(self, checkpoint: Callable[[], None], due: bool = True) -> None:
        """Between iterations: checkpoint() if due, or if a signal was noted before this point, then that
        signal's earlier meaning. Its default ends the run (RunStopped); an earlier handler is called, and
        training goes on if it returns. A signal noted during the checkpoint waits for the next point."""
        noted = self.pending
        if due or noted is not None:
            checkpoint()
        if noted is not None:
            self._cancel_deadline()
            self.pending = None
            self._act(noted, None, at_once=False)

    def _cancel_deadline(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline.join()  # had it sent its signal already, Python's handler runs before this returns
            self._deadline = None

    def _act(self, signum: int, frame, at_once: bool) -> None:
        previous = self._previous.get(signum, signal.SIG_DFL)
        self.acted = signum  # a stop, or submitit's requeue and exit: the run is preempted, not failed
        if not callable(previous):  # SIG_DFL: these signals' default ends the process
            raise RunStopped(signum, at_once)
        LOGGER.warning("%s: calling the handler installed before the run", signal.Signals(signum).name)
        previous(signum, frame)
        self.acted = None  # it returned: the run goes on
