import errno
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from flowdet_plugin import cli
from flowdet_plugin.common import writing
from flowdet_plugin.export import clip_writer
from flowdet_plugin.sources.clip import SimulatedClip


def _records(clip):
    frames = list(clip)
    return frames, [f.to_record() for f in frames]


def test_same_seed_same_frames_and_ground_truth(small_spec):
    spec = small_spec()
    fa, ra = _records(SimulatedClip(spec, seed=3, frames=4, with_flow=True))
    fb, rb = _records(SimulatedClip(spec, seed=3, frames=4, with_flow=True))
    _, rc = _records(SimulatedClip(spec, seed=4, frames=4))
    assert ra == rb
    for a, b in zip(fa, fb):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.flow, b.flow, equal_nan=True)
    assert ra != rc


def _user_yaml(tmp_path, **over):
    data = {
        "name": "mini",
        "ego": {"profile": [{"speed": 10.0, "duration": 5.0}]},
        "camera": {"width": 96, "height": 64},
        "duration": 1.0,
        "seed": 5,
        **over,
    }
    path = tmp_path / "mini.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_render_writes_complete_clip(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["render", str(_user_yaml(tmp_path)), "--frames", "5", "--out", str(out), "--flow", "--depth"]) == 0
    wrote = capsys.readouterr().out.strip().splitlines()[-1]  # the line lists everything written, by name
    assert wrote == (
        f"wrote 5 frames to {out}/ (annotations.coco.json, depth/, flow/, frames.jsonl, frames/, preview.mp4, "
        "scenario.json)"
    )
    lines = (out / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 5 and len(list((out / "frames").glob("*.png"))) == 5
    assert len(list((out / "flow").glob("*.npy"))) == 5 and (out / "preview.mp4").stat().st_size > 0
    coco = json.loads((out / "annotations.coco.json").read_text())
    assert len(coco["images"]) == 5 and {c["name"] for c in coco["categories"]} == {"car", "truck", "bus"}
    depth = np.load(out / "depth" / "000000.npy")
    assert depth.shape == (64, 96) and np.isfinite(depth).any()
    first = json.loads(lines[0])
    assert {"regime", "ego", "camera", "objects"} <= set(first)


def test_failed_render_leaves_nothing_and_keeps_old_output(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier result")
    assert cli.main(["render", str(_user_yaml(tmp_path)), "--frames", "2", "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err

    calls = {"n": 0}
    original = clip_writer.ClipWriter.add

    def failing_add(self, frame):
        calls["n"] += 1
        if calls["n"] == 3:
            raise ValueError("disk full (simulated)")
        original(self, frame)

    monkeypatch.setattr(clip_writer.ClipWriter, "add", failing_add)
    assert cli.main(["render", str(_user_yaml(tmp_path)), "--frames", "5", "--out", str(out), "--overwrite"]) == 2
    assert (out / "keep.txt").read_text() == "earlier result"
    assert [p.name for p in tmp_path.iterdir() if "partial" in p.name] == []


def _refuse(exc: OSError):
    def write(*args, **kwargs):
        raise exc

    return write


@pytest.mark.parametrize(
    "target, attribute, write, message",
    [
        (np, "save", _refuse(OSError("245760 requested and 207840 written")), "depth/000000.npy: 245760 requested"),
        (np, "save", _refuse(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))), "depth/000000.npy: No space left"),
        (writing, "cv2", SimpleNamespace(imwrite=lambda *args: False), "frames/000000.png: the image could not be"),
    ],
)
def test_a_full_disk_names_the_file_being_written(tmp_path, monkeypatch, capsys, target, attribute, write, message):
    monkeypatch.setattr(target, attribute, write)
    out = tmp_path / "out"
    assert cli.main(["render", str(_user_yaml(tmp_path)), "--frames", "2", "--depth", "--out", str(out)]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("flowdet: error:")]
    assert len(errors) == 1 and message in errors[0], errors
    assert not out.exists()


def test_a_full_disk_while_a_run_writes_names_its_output(tmp_path, monkeypatch, capsys):
    """An OSError naming no file (here from the plots, after frames.jsonl and summary.json) names --out."""
    import errno

    import flowdet_plugin.runs.run as run_module

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(run_module, "plot_run", full)
    out = tmp_path / "out"
    argv = ["run", str(_user_yaml(tmp_path)), "--frames", "2", "--no-video", "--out", str(out)]
    assert cli.main(argv) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("flowdet: error:")]
    assert errors == [f"flowdet: error: {out} (while writing it): No space left on device"]
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["render", "no_such_scenario"], "unknown scenario 'no_such_scenario'"),
        (["render", "cruise", "--frames", "0"], "--frames must be positive"),
        (["dataset", "--out", "X", "--seeds", "5:7"], "seeds >= 10000"),
        # a config field's error names the option that set it, a list's position left out
        (["eval-detector", "--out", "X", "--input-size", "80x"], "flowdet: error: --input-size: expected WIDTHxHEIGHT"),
        (["train-policy", "--seed", "10000", "--V", "-1"], "flowdet: error: --V: Input should be greater than"),
        (["train-detector", "--model", "tiny", "--out", "X", "--train-seed", "1", "--epochs", "0"], "error: --epochs:"),
    ],
)
def test_cli_errors_are_clear(args, message, capsys):
    assert cli.main(args) == 2
    assert message in capsys.readouterr().err


def test_unwritable_output_dir_is_named(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = blocker / "sub"
    assert cli.main(["render", str(_user_yaml(tmp_path)), "--frames", "2", "--out", str(out)]) == 2
    assert str(out) in capsys.readouterr().err


def test_misspelt_field_in_user_yaml_is_named(tmp_path, capsys):
    path = _user_yaml(tmp_path, camera={"widht": 96})
    assert cli.main(["render", str(path), "--frames", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "camera.widht" in err and "mini.yaml" in err


def test_dataset_exports_coco_and_yolo(tmp_path):
    out = tmp_path / "ds"
    path = _user_yaml(tmp_path)
    assert (
        cli.main(["dataset", "--out", str(out), "--scenarios", str(path), "--seeds", "10000:10002", "--frames", "3"])
        == 0
    )
    coco = json.loads((out / "annotations.coco.json").read_text())
    assert len(coco["images"]) == 6 and len({i["id"] for i in coco["images"]}) == 6
    assert (out / "mini_s10000" / "labels" / "000000.txt").exists() and (out / "dataset.yaml").exists()
