"""The training, evaluation and dataset commands' validated settings, and the policy training's refusals."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from flowdet_plugin.training.config import DatasetConfig, EvalConfig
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


def test_evaluation_and_dataset_settings_keep_training_and_held_out_seeds_apart():
    assert EvalConfig(seeds=[3], range_seeds=[1, 2], input_sizes=["800X480"]).input_sizes == ["800x480"]
    assert DatasetConfig(split="eval", seeds=[1, 2]).frames == 150
    for model, bad in (
        (EvalConfig, {"seeds": [10000]}),
        (EvalConfig, {"range_seeds": [9999, 10000]}),
        (EvalConfig, {"c_th": 0.0}),
        (DatasetConfig, {"seeds": [9999]}),
        (DatasetConfig, {"split": "eval"}),  # the default seeds are training seeds
        (DatasetConfig, {"seeds": []}),
    ):
        with pytest.raises(ValidationError):
            model(**bad)


def test_train_policy_refuses_evaluation_seeds(capsys):
    from flowdet_plugin.cli import main

    assert main(["train-policy", "--seed", "3", "--out", "/tmp/never.safetensors"]) == 2
    assert "training seeds >= 10000" in capsys.readouterr().err
