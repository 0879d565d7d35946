"""Training and held-out evaluation of the detectors, apart from what runs them (``detectors/``), as
torchvision keeps ``references/detection`` apart from its models."""
