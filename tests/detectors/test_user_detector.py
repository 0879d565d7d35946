"""A user's own detector in place of ODN's network: the reference and its errors, the digest in run keys, the
latency calibrated at first use and cached, and the exported tiny (ONNX) and a Python class seeing what ours sees."""

from __future__ import annotations

import json
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from flowdet_plugin.cli import main
from flowdet_plugin.detectors.user import detector_class, detector_digest, open_user_detector, parse_detector_ref
from flowdet_plugin.export.staging import MANIFEST, OutputDirError
from flowdet_plugin.runs import user_detector
from flowdet_plugin.scoring.matching import iou_matrix
from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.selection.config import PAPER_INPUT_SIZE

ROOT = Path(__file__).resolve().parents[2]  # the repository

# Our integer network (its exact numerics) against the exported float32 graph run by onnxruntime: the two differ by
# the integer network's quantization, measured here (the exported-tiny test prints it with -s) up to 6.5e-3 in a
# score over 38 detections in 4 frames each of odn and hybrid, 35 of them at IoU >= 0.97; in 3 NMS kept the other of
# two overlapping candidates (IoU 0.58) whose scores the quantization reorders. The bounds: 0.02 in a score, a
# partner at IoU >= 0.5, and nine in ten partners at IoU >= 0.95.
SCORE_TOL, MIN_IOU, CLOSE_IOU = 0.02, 0.5, 0.95
C_TH = 0.5  # the run's threshold: a candidate within SCORE_TOL of it may pass in one and not the other

WRAPPED_TINY = '''
from flowdet_plugin.detectors.model import load_detector


class WrappedTiny:
    """Our tiny at the paper pair's input, through the contract of a user's class."""

    def __init__(self, device="cpu"):
        self.net = load_detector("tiny", device).at_input_size((480, 288))
        self.layout = self.net.layout

    def raw_outputs(self, batch):
        return self.net.raw_outputs(batch)
'''

AT_640 = """
import numpy as np

from flowdet_plugin.detectors.model import load_detector


class Det:
    layout = load_detector("tiny", "cpu").layout.model_dump()  # 640x384, and no at_input_size

    def raw_outputs(self, batch):
        return [np.zeros((len(batch), 18, 48, 80), np.float32)]
"""


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A latency cache of this module's own (``$XDG_CACHE_HOME``), shared by its tests: one calibration per model."""
    root = tmp_path_factory.mktemp("xdg_cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CACHE_HOME", str(root))
        yield root / "flowdet" / "latency"


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    """tiny exported at the paper pair's input, as docs/detectors.md's worked example does it."""
    path = tmp_path_factory.mktemp("model") / "tiny_480.onnx"
    assert main(["export-onnx", "--model", "tiny", "--input-size", "480x288", "--out", str(path)]) == 0
    return path


def _calibrations(folder: Path) -> dict[Path, dict]:
    """The cache's calibration files and what each holds."""
    return {p: json.loads(p.read_text()) for p in folder.glob("*.json") if p.name != MANIFEST}


def _write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def test_each_bad_reference_fails_in_one_line_naming_the_argument_and_the_file(tmp_path, capsys, monkeypatch):
    cases = {
        str(tmp_path / "gone.onnx"): r"detector: .*gone\.onnx: no such ONNX model",
        str(tmp_path / "gone.py:Det"): r"detector: .*gone\.py: no such Python file",
        str(_write(tmp_path / "model.pt", "x")): r"detector: .*model\.pt: expected a \.onnx model .*, not a \.pt file",
        str(_write(tmp_path / "det.py", "class Det: pass\n")): r"detector: .*det\.py: name the class in it",
        f"{tmp_path / 'det.py'}:1st": r"detector: .*det\.py:1st: '1st' after ':' is not a class name",
        str(_write(tmp_path / "lone.onnx", "x")): r"detector: .*lone\.onnx: its layout file lone\.layout\.json is not",
        "no_such_package.module:Det": r"detector: no_such_package\.module: no such module",
    }
    for reference, message in cases.items():
        with pytest.raises(ValueError, match=message):
            parse_detector_ref(reference)
    module = _write(tmp_path / "mine.py", "class Other:\n    pass\n\n\nclass NoMethod:\n    layout = None\n")
    with pytest.raises(ValueError, match=r"detector: .*mine\.py: no class 'Mine' \(it defines NoMethod, Other\)"):
        detector_class(parse_detector_ref(f"{module}:Mine"))
    with pytest.raises(
        ValueError, match=r"detector: .*mine\.py:NoMethod: the class has no raw_outputs\(batch\) method"
    ):
        detector_class(parse_detector_ref(f"{module}:NoMethod"))
    broken = _write(
        tmp_path / "layoutless.py", "class Det:\n    layout = 3\n    def raw_outputs(self, batch):\n        return []\n"
    )
    with pytest.raises(ValueError, match=r"detector: layoutless\.py:Det: layout must be a DenseLayout .*, got int"):
        open_user_detector(parse_detector_ref(f"{broken}:Det"))

    from flowdet_plugin.envs.scenario_env import ScenarioEnv

    with pytest.raises(ValueError, match=r"^detector: .*gone\.onnx: no such ONNX model$"):
        ScenarioEnv("stop_and_go", detector=str(tmp_path / "gone.onnx"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    at_640 = _write(tmp_path / "at_640.py", AT_640)
    with pytest.raises(ValueError, match=r"action 'odn': at_640\.py:Det \(Python\): .* reads only its declared input "):
        ScenarioEnv("stop_and_go", detector=f"{at_640}:Det")  # refused before a frame is rendered or timed
    assert not (tmp_path / "xdg").exists()
    out = tmp_path / "run"
    assert main(["run", "stop_and_go", "--detector", str(tmp_path / "model.pt"), "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith(f"flowdet: error: --detector: {tmp_path / 'model.pt'}: expected a .onnx")
    assert not out.exists()


def test_the_digest_and_the_run_key_follow_the_bytes_not_the_path(tmp_path):
    from flowdet_plugin.detectors.user import task_detector
    from flowdet_plugin.sweep import keys
    from flowdet_plugin.sweep.spec import SweepSpec

    model, elsewhere = tmp_path / "a" / "mine.onnx", tmp_path / "b" / "copy.onnx"
    for path in (model, elsewhere):  # the digest reads bytes only: any will do here
        path.parent.mkdir()
        path.write_bytes(b"graph bytes")
        path.with_suffix(".layout.json").write_text('{"layout": "its fields"}')
    digest = detector_digest(parse_detector_ref(str(model)))
    assert detector_digest(parse_detector_ref(str(elsewhere))) == digest  # the same bytes elsewhere

    def spec(**detector) -> SweepSpec:
        return SweepSpec(name="t", scenarios=["stop_and_go"], seeds=[3], policies=["odn"], frames=3, **detector)

    def key(path: Path) -> str:
        ((k, params),) = keys.keyed_tasks(spec(detector=str(path)).tasks())
        assert params["locations"] == {"detector": str(path.resolve())}  # beside the key, not in it
        assert params["detector"] == detector_digest(parse_detector_ref(str(path)))
        return k

    first, (params,) = key(model), spec(detector=str(model)).tasks()
    assert key(elsewhere) == first and keys.keyed_tasks(spec().tasks())[0][0] != first  # the model, not its path
    model.with_suffix(".layout.json").write_text('{"layout": "other fields"}')  # the layout file is part of it
    assert key(model) != first
    with pytest.raises(ValueError, match=r"detector: .*mine\.onnx changed since the sweep started"):
        task_detector(params)  # a worker refuses bytes its task was not keyed with
    model.with_suffix(".layout.json").write_text('{"layout": "its fields"}')
    assert key(model) == first and task_detector(params) == str(model.resolve())
    model.write_bytes(b"other graph bytes")
    assert key(model) != first

    source = _write(tmp_path / "det.py", WRAPPED_TINY)
    digest = detector_digest(parse_detector_ref(f"{source}:WrappedTiny"))
    assert digest != detector_digest(parse_detector_ref(f"{source}:Other"))  # the class is part of it
    _write(source, WRAPPED_TINY + "\n# an edit\n")
    assert detector_digest(parse_detector_ref(f"{source}:WrappedTiny")) != digest


def test_the_latency_is_calibrated_once_and_reused_only_while_nothing_changed(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    timed = []

    def calibrate(ref, ours, content, **_):
        timed.append(content["detector"])
        return {"content": content, "ratios": {"odn": 2.0, "hybrid": 1.5}}

    monkeypatch.setattr(user_detector, "_calibrate", calibrate)
    source = _write(tmp_path / "det.py", WRAPPED_TINY)
    ref, folder = parse_detector_ref(f"{source}:WrappedTiny"), tmp_path / "cache"
    pair = action_set("paper")
    assert user_detector.calibrated_ratios(ref, pair, device="cpu", cache_dir=folder) == {"odn": 2.0, "hybrid": 1.5}
    assert user_detector.calibrated_ratios(ref, pair, device="cpu", cache_dir=folder) == {"odn": 2.0, "hybrid": 1.5}
    assert len(timed) == 1 and (folder / MANIFEST).is_file()  # a folder of flowdet's own
    user_detector.calibrated_ratios(ref, action_set("sizes"), device="cpu", cache_dir=folder)  # other actions
    _write(source, WRAPPED_TINY + "\n# an edit\n")
    user_detector.calibrated_ratios(parse_detector_ref(f"{source}:WrappedTiny"), pair, device="cpu", cache_dir=folder)
    assert len(timed) == 3
    ((record, stored),) = [(p, c) for p, c in _calibrations(folder).items() if c["content"]["detector"] == timed[-1]]
    stored["content"]["machine"]["cpu"] = "another CPU"  # a cache file whose content is not this calibration's
    record.write_text(json.dumps(stored))
    user_detector.calibrated_ratios(parse_detector_ref(f"{source}:WrappedTiny"), pair, device="cpu", cache_dir=folder)
    assert len(timed) == 4

    foreign = tmp_path / "theirs"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(OutputDirError, match="not written by flowdet"):
        user_detector.calibrated_ratios(ref, pair, device="cpu", cache_dir=foreign)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]  # nothing written into a folder not ours

    setup, record = user_detector.detector_setup(15.0, detector=f"{source}:WrappedTiny")
    assert setup.profile.base_ms["odn"] == pytest.approx(2.0 * 6.0) and setup.profile.base_ms["odn_640"] == 7.872
    assert {a.name: a.detector for a in setup.selection.actions} == {"odn": ref.spelled, "hybrid": ref.spelled}
    assert record["cost_ratios"] == {"odn": 2.0, "hybrid": 1.5} and record["digest"] == detector_digest(ref)


def test_the_gymnasium_wrapper_takes_your_detector_and_a_given_profile_stands(tmp_path):
    import gymnasium as gym
    import highway_env  # noqa: F401

    from flowdet_plugin import FlowDetPerception
    from flowdet_plugin.selection.latency import LatencyProfile

    reference = f"{ROOT / 'examples' / 'my_detector.py'}:WrappedTiny"  # the docs' Python example
    env = gym.make("highway-v0", render_mode=None, config={"policy_frequency": 15, "simulation_frequency": 15})
    profile = LatencyProfile(base_ms={"odn": 8.0, "hybrid": 14.0}, platform_scale=18.0)  # loads 0.90 and 1.04
    wrapped = FlowDetPerception(env, detector=reference, profile=profile)
    try:
        spelled = parse_detector_ref(reference).spelled
        assert {a.name: a.detector for a in wrapped.perception.actions} == {"odn": spelled, "hybrid": spelled}
        assert wrapped.perception.runners[0].odn.name == "my_detector.py:WrappedTiny (Python)"
        assert wrapped.detector == {
            "detector": spelled,
            "digest": detector_digest(parse_detector_ref(reference)),
            "cost_ratios": None,
        }
        assert wrapped.operating_point.source == "given"  # its costs as given: nothing timed
    finally:
        wrapped.close()


def _episode(policy: str, frames: int = 4, **kwargs) -> list:
    """The Detections of each frame of a short stop_and_go episode (seed 3) under a fixed action."""
    from flowdet_plugin.envs.scenario_env import ScenarioEnv

    with warnings.catch_warnings():  # the operating point with a detector's own costs may leave nothing to trade
        warnings.filterwarnings("ignore", message="flowdet: (every|no) action keeps up")
        env = ScenarioEnv("stop_and_go", policy=policy, frames=frames, **kwargs)
    try:
        _, info = env.reset(seed=3)
        seen = [env.last_detections]
        for _ in range(frames - 1):
            _, _, _, _, info = env.step([info["profile_speed"]])
            seen.append(env.last_detections)
        return seen
    finally:
        env.close()


def _paired(ours, theirs) -> list[tuple[float, float, float]]:
    """(IoU, |score difference|, largest box-edge difference [px]) of each detection of ours and its partner in
    theirs, after checking that every detection of either side has one within the float32 bounds (one within
    SCORE_TOL of the threshold may pass on one side only)."""
    pairs = []
    for a, b, side in ((ours, theirs, "ours"), (theirs, ours, "theirs")):
        iou = iou_matrix(a.boxes, b.boxes) if len(a) and len(b) else np.zeros((len(a), len(b)))
        for i in range(len(a)):
            j = int(iou[i].argmax()) if len(b) else None
            if j is None or iou[i, j] < MIN_IOU:
                assert a.scores[i] < C_TH + SCORE_TOL, f"{side} {i}: no partner within IoU {MIN_IOU}"
                continue
            score = abs(float(a.scores[i]) - float(b.scores[j]))
            assert score <= SCORE_TOL and a.class_ids[i] == b.class_ids[j], f"{side} {i}: score {score}"
            if side == "ours":
                pairs.append((float(iou[i, j]), score, float(np.abs(a.boxes[i] - b.boxes[j]).max())))
    return pairs


@pytest.mark.slow
def test_the_exported_tiny_as_your_detector_sees_what_ours_sees(exported, cache):
    pairs = []
    for policy in ("odn", "hybrid"):
        ours, theirs = _episode(policy), _episode(policy, detector=str(exported))
        pairs += [p for a, b in zip(ours, theirs, strict=True) for p in _paired(a, b)]
    assert len(pairs) >= 20
    iou, score, edge = zip(*pairs)
    assert np.mean(np.array(iou) >= CLOSE_IOU) >= 0.9
    print(
        f"{len(pairs)} detections: IoU >= {min(iou):.7f}, score within {max(score):.1e}, box edges {max(edge):.1e} px"
    )
    digest = detector_digest(parse_detector_ref(str(exported)))
    assert [c["content"]["detector"] for c in _calibrations(cache).values()].count(digest) == 1  # first use only


@pytest.mark.slow
def test_a_python_class_wrapping_our_network_is_a_drop_in(tmp_path, cache):
    source = _write(tmp_path / "wrapped.py", WRAPPED_TINY)
    reference = f"{source}:WrappedTiny"
    ours, theirs = _episode("hybrid"), _episode("hybrid", detector=reference)
    assert sum(len(d) for d in ours) >= 10
    for a, b in zip(ours, theirs, strict=True):
        assert a.to_records() == b.to_records()  # the same network at the same numerics: the same bytes
    detector = open_user_detector(parse_detector_ref(reference), "cpu")
    assert detector.name == "wrapped.py:WrappedTiny (Python)"
    with pytest.raises(ValueError, match=r"reads only its declared input 480x288, not 640x384"):
        detector.at_input_size((640, 384))
    assert (detector.layout.input_width, detector.layout.input_height) == PAPER_INPUT_SIZE


@pytest.mark.slow
def test_flowdet_run_and_compare_take_your_detector(tmp_path, exported, cache):
    common = ["stop_and_go", "--frames", "3", "--one-process"]
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    assert main(["run", *common, "--policy", "odn", "--no-video", "--out", str(ours)]) == 0
    assert (
        main(["run", *common, "--policy", "odn", "--no-video", "--detector", str(exported), "--out", str(theirs)]) == 0
    )
    summary = json.loads((theirs / "summary.json").read_text())
    record = summary["detector"]
    assert record["digest"] == detector_digest(parse_detector_ref(str(exported)))
    assert {a["name"]: a["detector"] for a in summary["actions"]} == {"odn": str(exported), "hybrid": str(exported)}
    assert summary["profile"]["base_ms"]["odn"] == pytest.approx(6.0 * record["cost_ratios"]["odn"], abs=1e-3)
    for a, b in zip(*((json.loads(line) for line in (d / "frames.jsonl").open()) for d in (ours, theirs))):
        assert len(a["detections"]) == len(b["detections"])  # integer network vs float32 graph: SCORE_TOL's note
        for x, y in zip(a["detections"], b["detections"]):
            assert np.allclose(x["box"], y["box"], atol=1.0) and abs(x["score"] - y["score"]) <= SCORE_TOL
    out = tmp_path / "compare"
    assert (
        main(["compare", *common, "--policies", "odn", "lyapunov", "--detector", str(exported), "--out", str(out)]) == 0
    )
    assert json.loads((out / "compare.json").read_text())["detector"] == record
