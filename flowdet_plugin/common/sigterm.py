"""SIGTERM (``timeout``, ``kill``) ends a command as Ctrl-C does: the exception unwinds it, so its
staging folders are removed and its child processes stopped, and the command line exits with 143."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, ``kill``), raised where the command is: it ends as on Ctrl-C, its stage removed."""


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While a command runs, SIGTERM raises ``Terminated`` in it. Where Python swallows that exception (it
    landed in an at-fork or ``__del__`` callback, which report and drop exceptions) the signal is sent again
    from a helper thread a moment later, once that callback has returned."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hook, owner = sys.unraisablehook, os.getpid()

    def on_sigterm(signum, frame) -> None:
        if os.getpid() != owner:  # a forked child (the render process) not yet on its own handlers: just end
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
        raise Terminated

    def resend(unraisable) -> None:
        if isinstance(unraisable.exc_value, Terminated):
            again = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGTERM))
            again.daemon = True
            again.start()
        else:
            hook(unraisable)

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    sys.unraisablehook = resend
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = hook
