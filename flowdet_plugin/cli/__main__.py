"""``python -m flowdet_plugin.cli``: the command line run as a module."""

from flowdet_plugin.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
