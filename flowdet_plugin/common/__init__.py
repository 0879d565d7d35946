"""Small shared helpers with no flowdet imports:

- ``atomic``: files written whole or not at all; ``writing``: write errors that name their file;
- ``camera_size``: ``WxH`` camera sizes; ``frame_time``: which frame a moment falls on;
- ``file_digest`` and ``tensor_digest``: SHA-256 of files and of weights' tensors;
- ``machine``: what a timing ran on (CPU, threads, device, stolen CPU); ``stage_clock``: wall time per stage;
- ``processes``: thread caps, spawn environment and the parent watchdog of child processes;
  ``shared_ring``: arrays handed between processes through shared memory; ``sigterm``: SIGTERM as Ctrl-C;
- ``plotting``: pyplot on the Agg backend; ``progress``: progress bars on a terminal, lines in a log.
"""
