"""Where Frames come from: a render of a scenario, a clip folder, a video or images, or any highway-env env.

- ``world``: a scenario's simulation and renderer; ``render_process``: the world in a second process;
  ``frames``: a world state + its ground truth -> a ``Frame``; ``clip``: ``SimulatedClip``;
- ``clip_folder``: a folder ``flowdet render`` wrote, read back; ``clip_checks``: its checks;
  ``unlabelled``: a video or an image folder; ``choice``: which of them a run reads;
- ``env_camera``: the ego camera of any highway-env env; ``regimes``: the causal ego regime labels.
"""
