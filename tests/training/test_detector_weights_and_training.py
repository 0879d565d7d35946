"""Weights files (round trip, clear errors) and the training step (loss goes down on real renders)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flowdet_plugin.detectors.architectures import DESIGNS
from flowdet_plugin.detectors.layout import DenseLayout, GridSpec
from flowdet_plugin.detectors.model import TorchDetector, load_detector
from flowdet_plugin.detectors.network import ArchSpec, GridDetector
from flowdet_plugin.detectors.weights import WeightsError, save_weights
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.data import frame_labels, resize_to_input
from flowdet_plugin.training.integer_calibration import calibrate
from flowdet_plugin.training.loss import detection_loss
from flowdet_plugin.training.train import fit_anchors, make_batch

SMALL = DenseLayout(
    input_width=160,
    input_height=96,
    class_names=("car", "truck", "bus"),
    grids=[
        GridSpec(stride=8, anchors=((6, 5), (12, 9), (20, 14))),
        GridSpec(stride=16, anchors=((30, 20), (50, 35), (90, 60))),
    ],
)
ARCH = ArchSpec(widths=(8, 16, 32, 64), depths=(0, 0, 1, 1), neck=32)


def small_net(seed: int = 0) -> GridDetector:
    torch.manual_seed(seed)
    return GridDetector(ARCH, SMALL).eval()


def test_weights_round_trip_gives_identical_outputs(tmp_path):
    net = small_net()
    with torch.no_grad():  # files hold float16: start from weights that float16 represents exactly
        for v in net.state_dict().values():
            if v.is_floating_point():
                v.copy_(v.half().float())
    image = (np.random.default_rng(0).random((96, 160, 3)) * 255).astype(np.uint8)
    integer = calibrate(net, np.stack([image, image[::-1]]), source="two test images")
    path = tmp_path / "w.safetensors"
    save_weights(path, net, {"note": "test"}, integer=integer)
    record = {"integer_ranges": integer["ranges"]}
    for numerics in ("exact", "native"):
        loaded = load_detector(path, "cpu", numerics=numerics)
        ours = TorchDetector(net, "orig", record, numerics=numerics).raw_outputs(image[None])
        for a, b in zip(ours, loaded.raw_outputs(image[None])):
            np.testing.assert_array_equal(a, b)
    assert loaded.layout == SMALL and loaded.record["training"] == {"note": "test"}
    assert loaded.record["integer_calibration"]["source"] == "two test images"
    save_weights(tmp_path / "plain.safetensors", net, {})  # no ranges: native only, exact refused by name
    load_detector(tmp_path / "plain.safetensors", "cpu", numerics="native")
    with pytest.raises(WeightsError, match=r"plain: its weights carry no integer ranges.*calibrate-detector"):
        load_detector(tmp_path / "plain.safetensors", "cpu")


def test_missing_truncated_and_foreign_weights_are_clear_errors(tmp_path):
    with pytest.raises(WeightsError, match="nope.safetensors: weights file not found"):
        load_detector(tmp_path / "nope.safetensors")
    path = tmp_path / "w.safetensors"
    save_weights(path, small_net(), {})
    data = path.read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(WeightsError, match="cut.safetensors: (truncated|not a readable)"):
        load_detector(tmp_path / "cut.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(WeightsError, match="junk.safetensors"):
        load_detector(tmp_path / "junk.safetensors")
    from safetensors.torch import save_file

    save_file({"x": torch.zeros(2)}, str(tmp_path / "plain.safetensors"))
    with pytest.raises(WeightsError, match="no flowdet metadata"):
        load_detector(tmp_path / "plain.safetensors")


def test_weights_that_do_not_fit_the_declared_architecture_are_rejected(tmp_path):
    from safetensors.torch import load_file, save_file

    path = tmp_path / "w.safetensors"
    save_weights(path, small_net(), {})
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    state = load_file(str(path))
    key = next(k for k in state if k.startswith("heads.0") and k.endswith("weight"))
    state[key] = torch.zeros(5, *state[key].shape[1:])
    del state[next(k for k in state if k.startswith("stages.0"))]
    save_file(state, str(tmp_path / "bad.safetensors"), metadata=meta)
    with pytest.raises(
        WeightsError, match=r"do not match the declared architecture \(missing: stages.0.*wrong shape: heads.0"
    ):
        load_detector(tmp_path / "bad.safetensors")


def test_anchor_fit_recovers_clustered_box_sizes():
    rng = np.random.default_rng(0)
    wh = np.concatenate([rng.normal(c, 0.3, (100, 2)) for c in ([5, 4], [20, 12], [60, 40])])
    anchors = fit_anchors(wh, 3)
    np.testing.assert_allclose(anchors, [[5, 4], [20, 12], [60, 40]], atol=0.5)


@pytest.mark.slow
def test_a_few_training_steps_on_a_rendered_batch_lower_the_loss(small_spec):
    spec = small_spec("dense_traffic")
    frames = list(SimulatedClip(spec, seed=3, frames=12, frame_step=3))
    images = np.stack([resize_to_input(f.rgb, (160, 96)) for f in frames])
    labels = [frame_labels(f, (1.0, 1.0)) for f in frames]
    assert sum(len(lab["boxes"]) for lab in labels) >= 4
    torch.manual_seed(0)
    net = GridDetector(ARCH, SMALL)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    rng = np.random.default_rng(0)
    x, t, ig = make_batch(images, labels, np.arange(len(labels)), rng=rng, out_size=(160, 96))  # one fixed batch
    losses = []
    for _ in range(25):
        loss, _ = detection_loss(net(x), t, ig, layout=SMALL)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-5:]) < 0.75 * np.mean(losses[:3])  # measured: 3.3 -> 2.2


def test_registered_designs_meet_the_compute_ratio():
    from flowdet_plugin.detectors.network import count_macs
    from flowdet_plugin.training.train import build_layout

    labels = [{"boxes": [[0, 0, 0, w, w * 0.7] for w in np.linspace(4, 200, 20)]}]
    macs = {name: count_macs(GridDetector(DESIGNS[name].arch, build_layout(name, labels, 0))) for name in DESIGNS}
    assert macs["complex"] >= 3 * macs["tiny"]


def test_calibrate_detector_refuses_an_existing_or_misnamed_out_before_rendering_anything(tmp_path):
    from flowdet_plugin.detectors.model import weights_path
    from flowdet_plugin.training.integer_calibration import calibrate_weights

    taken = tmp_path / "taken.safetensors"
    taken.write_bytes(b"someone's file")
    cache = tmp_path / "cache"
    with pytest.raises(WeightsError, match=r"--out .*taken\.safetensors: exists; choose a new file"):
        calibrate_weights(weights_path("tiny"), taken, cache)
    with pytest.raises(WeightsError, match=r"--out .*tiny\.pt: expected a \.safetensors file name"):
        calibrate_weights(weights_path("tiny"), tmp_path / "tiny.pt", cache)
    assert taken.read_bytes() == b"someone's file" and not cache.exists()
