"""The REINFORCE baseline's training run: its validated settings and the command's refusals."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from flowdet_plugin.training.reinforce_config import PolicyTrainingConfig


def test_policy_training_settings_are_validated():
    assert PolicyTrainingConfig(seeds=[10000]).episodes == 150
    for bad, field in (
        ({"seeds": []}, "seeds"),
        ({"seeds": [10000, 3]}, "seeds"),
        ({"seeds": [10000], "episodes": 0}, "episodes"),
        ({"seeds": [10000], "V": -1.0}, "V"),
        ({"seeds": [10000], "epochs": 3}, "epochs"),
    ):
        with pytest.raises(ValidationError) as raised:
            PolicyTrainingConfig(**bad)
        assert raised.value.errors()[0]["loc"][0] == field


def test_train_policy_refuses_evaluation_seeds(capsys):
    from flowdet_plugin.cli import main

    assert main(["train-policy", "--seed", "3", "--out", "/tmp/never.safetensors"]) == 2
    assert "training seeds >= 10000" in capsys.readouterr().err
