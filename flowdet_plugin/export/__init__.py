"""What commands write, and how: the output rule, clips, videos, tables and plots.

- ``staging``: the output rule of every command that writes a folder or a file (staged, then moved in);
- ``clip_writer``: a rendered clip's folder (``ClipWriter``, ``write_frames``); ``coco_merge``: clips'
  COCO files merged into one dataset; ``preview``: H.264 video; ``annotate``: a run's annotated frame;
- ``report``: an experiment's JSON, Markdown and PNGs; ``policy_table``: the compare table;
  ``run_plots``: a run's queue.png and latency_cdf.png.
"""
