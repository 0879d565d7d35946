"""The shipped weights: accuracy on a short held-out clip, ONNX round trip, the CLI around them."""

from __future__ import annotations

import hashlib
import json
import warnings

import numpy as np
import pytest
import torch

from flowdet_plugin.cli import main
from flowdet_plugin.detectors.model import WEIGHTS_DIR, load_detector
from flowdet_plugin.detectors.onnx_adapter import OnnxDetector, declaration_path, export_onnx
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.evaluate import run_detector, score
from scenarios.catalogue import load_scenario

# cruise seed 7, first 45 frames: mAP50 0.806 measured with the shipped weights (full clips: MODEL_CARD.md).
TINY_MAP50_FLOOR = 0.72
# range probe seed 2 with the shipped tiny (640x384): every frame detected from 110 m in, the first at 149 m.
RANGE_FLOOR_M = 90.0


@pytest.fixture(scope="module")
def tiny():
    return load_detector("tiny", "cpu")


@pytest.fixture(scope="module")
def held_out_frames():
    return list(SimulatedClip(load_scenario("stop_and_go"), seed=8, frames=30, frame_step=10))


def test_shipped_weights_fit_the_size_budget():
    files = list(WEIGHTS_DIR.glob("*.safetensors"))
    assert {f.stem for f in files} == {"tiny", "complex"}
    assert sum(f.stat().st_size for f in files) <= 10 * 1024 * 1024
    assert (WEIGHTS_DIR / "MODEL_CARD.md").is_file()


@pytest.mark.slow
def test_shipped_tiny_reaches_its_stated_map50_on_a_short_held_out_clip(tiny):
    m = score(run_detector(tiny, [(load_scenario("cruise"), 7)], frames=45))
    assert m["overall"]["objects"] > 50
    assert m["overall"]["mAP50"] >= TINY_MAP50_FLOOR


@pytest.mark.slow
def test_onnx_round_trip_gives_the_same_detections(tiny, held_out_frames, tmp_path, capfd):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = export_onnx(tiny, tmp_path / "tiny.onnx")
    assert [str(w.message) for w in caught] == []  # the export warns of nothing and prints nothing
    printed = capfd.readouterr()
    assert "[torch.onnx]" not in printed.out + printed.err and "torchvision" not in printed.err
    onnx = OnnxDetector(path)
    assert onnx.name == "tiny.onnx (ONNX)"  # its results are labelled as the exported file's, not as tiny's
    native = load_detector("tiny", "cpu", numerics="native")  # the float32 network the graph holds
    total = 0
    for frame in held_out_frames:
        ours, theirs = native.detect(frame.rgb, 0.3), onnx.detect(frame.rgb, 0.3)
        assert len(ours) == len(theirs)
        np.testing.assert_allclose(ours.boxes, theirs.boxes, atol=1e-2)
        np.testing.assert_allclose(ours.scores, theirs.scores, atol=1e-4)
        assert ours.class_ids.tolist() == theirs.class_ids.tolist() and ours.cells.tolist() == theirs.cells.tolist()
        total += len(ours)
    assert total > 5


def test_detection_is_deterministic(tiny, held_out_frames):
    a, b = tiny.detect(held_out_frames[0].rgb, 0.2), tiny.detect(held_out_frames[0].rgb, 0.2)
    assert len(a) > 0 and a.to_records() == b.to_records()


@pytest.mark.slow
def test_onnx_adapter_rejects_a_declaration_that_does_not_fit(tiny, tmp_path):
    path = export_onnx(tiny, tmp_path / "tiny.onnx")
    good = json.loads(declaration_path(path).read_text())
    frame = np.zeros((384, 640, 3), np.uint8)

    def declare(**change) -> None:
        decl = json.loads(json.dumps(good))
        for key, value in change.items():
            target = decl["layout"] if key in decl["layout"] else decl
            target[key] = value
        declaration_path(path).write_text(json.dumps(decl))

    declare(grids=good["layout"]["grids"][:2], output_names=good["output_names"][:2])
    with pytest.raises(ValueError, match="do not match the 2 declared grids"):
        OnnxDetector(path)
    grids = json.loads(json.dumps(good["layout"]["grids"]))
    grids[0]["anchors"] = grids[0]["anchors"][:2]
    declare(grids=grids)
    with pytest.raises(
        ValueError, match=r"grid_s8 has shape \(1, 24, 48, 80\), the declared layout needs \(1, 16, 48, 80\)"
    ):
        OnnxDetector(path).detect(frame)
    declare(input_widht=480)
    with pytest.raises(ValueError, match=r"tiny.layout.json: input_widht: Extra inputs are not permitted"):
        OnnxDetector(path)


def test_eval_detector_cli_writes_coco_files_and_metrics(tmp_path, capsys):
    out = tmp_path / "eval"
    assert (
        main(
            [
                "eval-detector",
                "--model",
                "tiny",
                "--scenario",
                "cruise",
                "--seed",
                "3",
                "--frames",
                "6",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"overall", "per_regime", "per_distance", "per_visibility"} <= set(metrics)
    assert {"mAP50", "mAP50_95", "precision@0.5", "recall@0.5"} <= set(metrics["overall"])
    results = json.loads((out / "detections.coco.json").read_text())
    gt = json.loads((out / "annotations.coco.json").read_text())
    assert len(gt["images"]) == 6 and all({"image_id", "category_id", "bbox", "score"} == set(r) for r in results)
    assert (
        main(["eval-detector", "--model", "tiny", "--seed", "10001", "--frames", "2", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "held-out seeds" in capsys.readouterr().err


@pytest.mark.slow
def test_train_detector_cli_trains_checkpoints_and_resumes(tmp_path, capsys):
    args = [
        "train-detector",
        "--model",
        "tiny",
        "--scenarios",
        "cruise",
        "--seeds",
        "10000",
        "--approach-seeds",
        "10001",
        "--clip-frames",
        "8",
        "--frame-step",
        "2",
        "--epochs",
        "1",
        "--batch-size",
        "2",
        "--out",
        str(tmp_path / "run"),
        "--cache",
        str(tmp_path / "cache"),
        "--workers",
        "1",
    ]
    assert main(args) == 0
    first = (tmp_path / "run" / "tiny.safetensors").read_bytes()
    assert (tmp_path / "run" / "checkpoint.pt").is_file()
    record = json.loads((tmp_path / "run" / "training.json").read_text())
    assert record["images"] == 4 + 3 and record["config"]["seeds"] == [10000]  # 8 ticks: 4 + 3 approach frames
    assert main(args) == 0  # resume: nothing left to train, same weights
    assert "resuming tiny from epoch 1" in capsys.readouterr().out
    assert (tmp_path / "run" / "tiny.safetensors").read_bytes() == first
    again = [a if a != str(tmp_path / "run") else str(tmp_path / "run2") for a in args]
    assert main(again) == 0  # same seed and settings, same data cache: the same weights
    from safetensors.torch import load_file

    first_state, second_state = (
        load_file(str(tmp_path / "run" / "tiny.safetensors")),
        load_file(str(tmp_path / "run2" / "tiny.safetensors")),
    )
    assert all(torch.equal(first_state[k], second_state[k]) for k in first_state)
    bad = [a if a != "10000" else "42" for a in args]
    assert main(bad) == 2
    assert "seeds: detector training uses seeds >= 10000" in capsys.readouterr().err
    tuned = [*again[: again.index("--out") + 1], str(tmp_path / "run3"), *again[again.index("--out") + 2 :]]
    assert main([*tuned, "--init", str(tmp_path / "run" / "tiny.safetensors")]) == 0  # fine-tune from a file
    record = json.loads((tmp_path / "run3" / "training.json").read_text())
    assert record["config"]["init_sha256"] == hashlib.sha256(first).hexdigest()
    capsys.readouterr()
    wrong = [a if a != str(tmp_path / "run3") else str(tmp_path / "run4") for a in tuned]
    assert main([*wrong, "--init", str(WEIGHTS_DIR / "complex.safetensors")]) == 2  # not tiny's design
    assert "complex.safetensors is another design" in capsys.readouterr().err


@pytest.mark.slow
def test_shipped_tiny_sees_a_stopped_car_on_an_empty_road_beyond_90_m(tiny):
    from flowdet_plugin.training.detection_range import detection_ranges

    (curve,) = detection_ranges([tiny], seeds=(2,))  # held out; MODEL_CARD.md has seeds 1-8
    assert curve.range_at_rate(1.0) >= RANGE_FLOOR_M  # every frame nearer than that is a detection
    assert curve.first_detected_m[0] >= RANGE_FLOOR_M + 10.0
