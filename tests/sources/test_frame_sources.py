"""Frames from any source (docs/design.md §1): a recorded clip gives exactly what the live render gives, frames
without ground truth run unscored, another camera's Frames go through the same perception step, and
bad input is an error that names the file and leaves nothing half-written."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import copy_tree, small_scenario

from flowdet_plugin.cli import main
from flowdet_plugin.export.preview import PreviewWriter
from flowdet_plugin.report import REPORT

ROOT = Path(__file__).resolve().parents[2]
FRAMES = 24
TIMING = ("wall_ms_per_frame", "frames_per_second")


@pytest.fixture(scope="module")
def clip_and_live(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A rendered clip of a small stop_and_go (seed 4) and a live `flowdet run` of the same frames."""
    root = tmp_path_factory.mktemp("sources")
    scenario = small_scenario(root)
    assert main(["render", str(scenario), "--seed", "4", "--frames", str(FRAMES), "--out", str(root / "clip")]) == 0
    argv = ["run", str(scenario), "--seed", "4", "--frames", str(FRAMES), "--out", str(root / "live")]
    assert main(argv) == 0
    return root, root / "clip", root / "live"


def _summary(folder: Path) -> dict:
    data = json.loads((folder / "summary.json").read_text())
    return {k: v for k, v in data.items() if k not in (*TIMING, "config")}


@pytest.mark.slow
def test_run_on_a_recorded_clip_gives_every_result_of_the_live_run(clip_and_live):
    root, clip, live = clip_and_live
    assert main(["run", "--clip", str(clip), "--out", str(root / "recorded")]) == 0
    for name in ("frames.jsonl", "ground_truth.coco.json", "results.stream.json"):
        assert (root / "recorded" / name).read_bytes() == (live / name).read_bytes(), name
    assert _summary(root / "recorded") == _summary(live)  # scores, queue, decisions, sAP, scenario and seed
    assert "read_clip" in json.loads((root / "recorded" / "summary.json").read_text())["wall_ms_per_frame"]


@pytest.mark.slow
def test_the_latest_scheduler_on_a_clip_skips_and_scores_as_it_does_live(clip_and_live):
    root, clip, _ = clip_and_live
    args = ["--scheduler", "latest", "--platform-scale", "40", "--frames", "12", "--forecast", "kalman"]
    argv = ["run", str(small_scenario(root)), "--seed", "4", *args, "--out", str(root / "latest_live")]
    assert main(argv) == 0
    assert main(["run", "--clip", str(clip), *args, "--out", str(root / "latest_clip")]) == 0
    for name in ("frames.jsonl", "results.stream.json"):
        assert (root / "latest_clip" / name).read_bytes() == (root / "latest_live" / name).read_bytes(), name
    assert _summary(root / "latest_clip") == _summary(root / "latest_live")
    assert _summary(root / "latest_live")["queue"]["skipped_frames"] > 0  # the scheduler did skip frames


@pytest.mark.slow
def test_compare_on_a_recorded_clip_equals_compare_on_the_render(clip_and_live):
    root, clip, _ = clip_and_live
    policies = ["--policies", "odn", "lyapunov", "--frames", "12"]
    assert main(["compare", "--clip", str(clip), *policies, "--out", str(root / "cmp_clip")]) == 0
    argv = ["compare", str(small_scenario(root)), "--seed", "4", *policies, "--out", str(root / "cmp_live")]
    assert main(argv) == 0
    recorded, rendered = (json.loads((root / d / "compare.json").read_text()) for d in ("cmp_clip", "cmp_live"))
    assert recorded["policies"] == rendered["policies"] and recorded["timely_ceiling"] == rendered["timely_ceiling"]
    assert (
        recorded["scenario"]
        == rendered["scenario"]
        == {"name": "stop_and_go", "seed": 4, "camera": "160x96", "fps": 15.0}
    )


def test_images_without_ground_truth_decide_as_the_live_run_and_score_nothing(clip_and_live):
    root, clip, live = clip_and_live
    out = root / "images"
    assert main(["run", "--images", str(clip / "frames"), "--fps", "15", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scored"] is False and "no ground truth" in summary["not_scored_because"]
    assert "overall" not in summary and "streaming" not in summary
    assert not (out / "ground_truth.coco.json").exists() and not (out / "results.stream.json").exists()
    unscored = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    scored = [json.loads(line) for line in (live / "frames.jsonl").read_text().splitlines()]
    # the same images at the same times (index / fps here, to the last bit of a float): the same detections
    # and decisions; only the scores are absent
    timeless = lambda r: ({k: v for k, v in r["decision"].items() if k not in ("t", "available_t")}, r["detections"])
    assert [timeless(r) for r in unscored] == [timeless(r) for r in scored]
    assert [r["t"] for r in unscored] == pytest.approx([r["t"] for r in scored], abs=1e-12)
    assert all("scores" not in r and r["regime"] is None for r in unscored)
    assert {p.name for p in out.iterdir()} >= {"queue.png", "latency_cdf.png", "annotated.mp4", REPORT}
    assert "Not scored:" in (out / REPORT).read_text()


def test_a_video_runs_at_its_containers_rate_and_fps_overrides_it(clip_and_live, tmp_path):
    _, clip, _ = clip_and_live
    video = tmp_path / "camera.mp4"
    writer = PreviewWriter(video, 10.0)
    for png in sorted((clip / "frames").glob("*.png"))[:12]:
        writer.add_image(cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB))
    writer.close()
    assert main(["run", "--video", str(video), "--out", str(tmp_path / "v"), "--no-video"]) == 0
    summary = json.loads((tmp_path / "v" / "summary.json").read_text())
    assert summary["frames"] == 12 and summary["scenario_fps"] == 10.0 and summary["scenario"]["camera"] == "160x96"
    assert main(["run", "--video", str(video), "--fps", "20", "--frames", "5", "--out", str(tmp_path / "w")]) == 0
    summary = json.loads((tmp_path / "w" / "summary.json").read_text())
    assert summary["frames"] == 5 and summary["scenario_fps"] == 20.0


@pytest.mark.slow
def test_another_cameras_frames_through_the_adapter_example_score_as_the_live_run(clip_and_live):
    _, clip, live = clip_and_live
    printed = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "camera_adapter.py"), str(clip)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    capture = json.loads((live / "summary.json").read_text())["overall"]["capture"]
    assert f"capture recall {capture['recall']:.4f} ({capture['found']}/{capture['objects']})" in printed
    decisions = [json.loads(line)["decision"]["action"] for line in (live / "frames.jsonl").read_text().splitlines()]
    assert re.findall(r" s  (\w+) +Q=", printed) == decisions


def _fails(argv: list[str], out: Path, capsys, *expected: str) -> None:
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for text in expected:
        assert text in err, err
    assert not out.exists() and not list(out.parent.glob(f".{out.name}.*"))  # nothing half-written


def test_a_run_never_replaces_the_clip_it_reads(clip_and_live, tmp_path, capsys):
    _, clip, _ = clip_and_live
    before = sorted(p.name for p in clip.iterdir())
    for argv in (
        ["run", "--clip", str(clip)],
        ["compare", "--clip", str(clip)],
        ["run", "--images", str(clip / "frames"), "--fps", "15"],
    ):
        assert main([*argv, "--out", str(clip), "--overwrite"]) == 2
        assert f"output directory {clip} holds the input" in capsys.readouterr().err
    assert sorted(p.name for p in clip.iterdir()) == before and len(list((clip / "frames").iterdir())) == FRAMES


def test_bad_sources_are_errors_that_name_the_file(clip_and_live, tmp_path, capsys):
    _, clip, _ = clip_and_live
    out = tmp_path / "out"
    not_a_clip = tmp_path / "photos"
    not_a_clip.mkdir()
    _fails(["run", "--clip", str(not_a_clip)], out, capsys, f"--clip {not_a_clip}: not a clip (no scenario.json)")
    missing = copy_tree(clip, tmp_path / "missing")
    (missing / "frames" / "000007.png").unlink()
    _fails(["run", "--clip", str(missing)], out, capsys, f"{missing / 'frames' / '000007.png'}: missing")
    corrupt = copy_tree(clip, tmp_path / "corrupt")
    (corrupt / "frames" / "000003.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    _fails(["run", "--clip", str(corrupt)], out, capsys, "000003.png: not a readable image")
    broken = copy_tree(clip, tmp_path / "broken")
    lines = (broken / "frames.jsonl").read_text().splitlines()
    (broken / "frames.jsonl").write_text("\n".join([*lines[:5], "{not json", *lines[6:]]) + "\n")
    _fails(["run", "--clip", str(broken)], out, capsys, "frames.jsonl: line 6 is not JSON")
    _fails(["run", "--clip", str(clip), "--seed", "5"], out, capsys, "seed: the frames of clip are already made")
    _fails(["run", "--clip", str(clip), "--frames", "99"], out, capsys, f"--frames 99: the clip {clip} has {FRAMES}")
    fake = tmp_path / "fake.mp4"
    fake.write_text("not a video")
    _fails(["run", "--video", str(fake)], out, capsys, f"--video {fake}: cannot be decoded")
    _fails(["run", "--images", str(clip / "frames")], out, capsys, "has no frame rate: give --fps")
    mixed = copy_tree(clip / "frames", tmp_path / "mixed")
    cv2.imwrite(str(mixed / "000010.png"), np.zeros((48, 80, 3), np.uint8))
    _fails(
        ["run", "--images", str(mixed), "--fps", "15"],
        out,
        capsys,
        "000010.png: 80x48 px, but the first frame is 160x96",
    )
    _fails(["compare", "--clip", str(not_a_clip)], out, capsys, "not a clip")
    listing = tmp_path / "listing"
    listing_clip = copy_tree(clip, listing)
    (listing / "frames.jsonl").write_text("[1, 2]\n")
    _fails(["run", "--clip", str(listing_clip)], out, capsys, "frames.jsonl: line 1 is not a frame record")
    bad_ego = copy_tree(clip, tmp_path / "bad_ego")
    rec = json.loads((bad_ego / "frames.jsonl").read_text().splitlines()[0])
    rec["ego"] = {"speed": "fast"}
    (bad_ego / "frames.jsonl").write_text(json.dumps(rec) + "\n")
    _fails(["run", "--clip", str(bad_ego)], out, capsys, "frames.jsonl: line 1: TypeError")
    with pytest.raises(SystemExit):  # argparse: one source at a time
        main(["run", "--clip", str(clip), "--images", str(clip / "frames")])


def _edited_clip(clip: Path, folder: Path, lines=None, scenario=None) -> Path:
    """A copy of ``clip`` with its frames.jsonl lines and / or its scenario.json record edited."""
    copy = copy_tree(clip, folder)
    if lines is not None:
        records = (copy / "frames.jsonl").read_text().splitlines()
        (copy / "frames.jsonl").write_text("\n".join(lines(records)) + "\n")
    if scenario is not None:
        meta = json.loads((copy / "scenario.json").read_text())
        scenario(meta["spec"])
        (copy / "scenario.json").write_text(json.dumps(meta))
    return copy


def _with_record(number: int, edit):
    """A frames.jsonl edit: line ``number``'s record changed by ``edit(record)`` (written as Python's json does)."""

    def lines(records: list[str]) -> list[str]:
        record = json.loads(records[number - 1])
        edit(record)
        return [*records[: number - 1], json.dumps(record), *records[number:]]

    return lines


def _set_object(field: str, value):
    return lambda record: record["objects"][0].__setitem__(field, value)


CLIP_FAULTS = {
    "line deleted": ({"lines": lambda r: r[:5] + r[6:]}, "frames.jsonl: line 6: frame 6 where frame 5 belongs"),
    "lines swapped": ({"lines": lambda r: [*r[:3], r[4], r[3], *r[5:]]}, "line 4: frame 4 where frame 3 belongs"),
    "line duplicated": ({"lines": lambda r: [*r[:4], r[3], *r[4:]]}, "line 5: frame 3 where frame 4 belongs"),
    "fps edited": (
        {"scenario": lambda spec: spec["camera"].update(fps=30.0)},
        "line 2: t = 0.06666666666666667 s, but frame 1 at the clip's 30 frames/s is at 0.033333 s",
    ),
    "camera edited": (
        {"scenario": lambda spec: spec["camera"].update(width=320, height=192)},
        "line 1: its camera is 160x96, but scenario.json's is 320x192",
    ),
    "NaN box": (
        {"lines": _with_record(3, _set_object("visible_box", [float("nan")] * 4))},
        "frames.jsonl: line 3 is not JSON (NaN is not a number strict JSON allows)",
    ),
    "infinite box": (
        {"lines": _with_record(3, _set_object("amodal_box", [0.0, 1.0, float("inf"), 9.0]))},
        "line 3 is not JSON (Infinity is not a number strict JSON allows)",
    ),
    "overflowing box": (
        {"lines": lambda r: [*r[:2], re.sub(r'"amodal_box": \[[^,]+', '"amodal_box": [1e999', r[2], count=1), *r[3:]]},
        "line 3: ValueError: amodal_box: expected finite numbers, got [inf,",
    ),
    "2-element box": (
        {"lines": _with_record(3, _set_object("amodal_box", [1.0, 2.0]))},
        "frames.jsonl: line 3: ValueError: amodal_box: expected 4 numbers [x0, y0, x1, y1], got [1.0, 2.0]",
    ),
    "absolute file name": (
        {"lines": _with_record(2, lambda record: record.update(file_name=str(ROOT / "README.md")))},
        "frames.jsonl: line 2: ValueError: file_name '/",
    ),
    "file name through ..": (
        {"lines": _with_record(2, lambda record: record.update(file_name="../clip/frames/000001.png"))},
        "frames.jsonl: line 2: ValueError: file_name '../clip/frames/000001.png': not inside the clip",
    ),
}


@pytest.mark.parametrize("fault", CLIP_FAULTS)
def test_a_clip_is_checked_against_itself_when_opened(clip_and_live, tmp_path, fault):
    from flowdet_plugin.sources.clip_folder import ClipFolder, SourceError

    _, clip, _ = clip_and_live
    edits, message = CLIP_FAULTS[fault]
    edited = _edited_clip(clip, tmp_path / "clip", **edits)
    with pytest.raises(SourceError) as raised:
        ClipFolder(edited)
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_opening_a_clip_reads_each_png_header_not_its_image(clip_and_live, tmp_path, monkeypatch, capsys):
    from flowdet_plugin.sources import clip_folder

    _, clip, _ = clip_and_live
    resized = copy_tree(clip, tmp_path / "resized")
    cv2.imwrite(str(resized / "frames" / "000010.png"), np.zeros((48, 80, 3), np.uint8))
    decoded = []
    monkeypatch.setattr(clip_folder, "read_rgb", lambda path: decoded.append(path))
    with pytest.raises(clip_folder.SourceError, match=r"000010.png: 80x48 px, but the clip's camera \(scenario.json\)"):
        clip_folder.ClipFolder(resized)
    assert len(clip_folder.ClipFolder(clip).entries) == FRAMES and decoded == []
    monkeypatch.undo()
    nan = _edited_clip(clip, tmp_path / "nan", lines=_with_record(3, _set_object("visible_box", [float("nan")] * 4)))
    _fails(["run", "--clip", str(nan)], tmp_path / "out", capsys, "frames.jsonl: line 3 is not JSON (NaN")


def test_a_raw_stream_shorter_than_frames_says_what_it_holds(clip_and_live, tmp_path, capsys):
    import imageio.v2 as imageio

    _, clip, _ = clip_and_live
    raw = tmp_path / "eight.h264"  # a raw H.264 stream: no container, so no frame count
    writer = imageio.get_writer(str(raw), format="FFMPEG", fps=15, codec="libx264", output_params=["-f", "h264"])
    for path in sorted((clip / "frames").iterdir())[:8]:
        writer.append_data(cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB))
    writer.close()
    _fails(
        ["run", "--video", str(raw), "--frames", "20"], tmp_path / "out", capsys, f"--frames 20: {raw} holds 8 frames"
    )
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    cv2.imwrite(str(tiny / "000000.png"), np.zeros((16, 16, 3), np.uint8))
    _fails(
        ["run", "--images", str(tiny), "--fps", "15"],
        tmp_path / "out",
        capsys,
        f"{tiny / '000000.png'}: 16x16 px is too small",
    )
