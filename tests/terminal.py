"""Run a CLI as from a terminal, where Ctrl-C (SIGINT) reaches it.

A shell starts its background jobs with SIGINT ignored (`nohup ... &`, a CI runner's script), and Python leaves a
SIGINT it starts with ignored; a test of Ctrl-C gives its child the default back, as a terminal would.
"""

import signal


def as_from_a_terminal() -> None:
    """subprocess.Popen's preexec_fn: SIGINT's default in the child, whatever the test runner ignores."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
