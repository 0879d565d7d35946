"""The ``flowdet`` console script: Ctrl-C while the modules are still importing (flowdet_plugin,
gymnasium, torch, pybullet, highway-env: about 5 s) ends quietly with status 130, as it does later
in a command. A top-level module, so that nothing is imported before the guard."""

from __future__ import annotations

import sys


def main() -> int:
    try:
        from flowdet_plugin.cli import main as cli_main
    except KeyboardInterrupt:
        print("flowdet: interrupted while starting; nothing was written", file=sys.stderr)
        return 130
    return cli_main()
