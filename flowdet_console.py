"""The ``flowdet`` console script: Ctrl-C while the modules are still importing (flowdet_plugin,
gymnasium, torch, pybullet, highway-env: about 5 s) ends quietly with status 130, as it does later
in a command. A top-level module, so that nothing is imported before the guard.

Some libraries import their optional parts inside a bare ``except:``, which swallows the
``KeyboardInterrupt`` of a Ctrl-C that lands there; so the guard also remembers the signal and
ends once the imports return, instead of starting the command.
"""

from __future__ import annotations

import signal
import sys

INTERRUPTED = 130


def main() -> int:
    interrupted = []

    def on_sigint(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    previous = signal.getsignal(signal.SIGINT)
    if previous is not signal.SIG_IGN:  # a parent that ignores Ctrl-C (a background job) keeps it ignored
        signal.signal(signal.SIGINT, on_sigint)
    try:
        from flowdet_plugin.cli import main as cli_main
    except KeyboardInterrupt:
        interrupted.append(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        print("flowdet: interrupted while starting; nothing was written", file=sys.stderr)
        return INTERRUPTED
    return cli_main()
