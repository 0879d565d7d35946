"""Training and held-out evaluation, apart from what runs the trained parts (``detectors/``, ``selection/``), as
torchvision keeps ``references/detection`` apart from its models.

- ``config``: ``TrainConfig``, ``EvalConfig`` and ``DatasetConfig`` (their commands' settings; load no torch);
- ``train``: the detector training run; ``data``, ``approach``, ``augment``, ``loss``: its data, approach
  scenes, augmentation and loss; ``integer_calibration``: the integer ranges of exact numerics
  (``flowdet calibrate-detector``);
- ``evaluate``, ``detection_range``: held-out scoring of a detector and its range probe (``flowdet eval-detector``);
- ``dataset``: COCO + YOLO data of rendered clips (``flowdet dataset``); ``model_card``: the shipped detectors' card;
- ``reinforce_config``: ``PolicyTrainingConfig`` (``flowdet train-policy``; loads no torch); ``reinforce``:
  REINFORCE training of the baseline policy on replays.
"""
