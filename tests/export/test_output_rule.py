"""The output rule, run keys from content, the operating point, bad values and the small items of issue 12.

Each test here failed before its fix: folders deleted or written into, cached runs reused after an
edit, a silent unstable operating point, NaN accepted, tracebacks instead of one line.
"""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from flowdet_plugin.cli import main
from flowdet_plugin.export.staging import (
    MANIFEST,
    OutputDirError,
    read_manifest,
    resumable_output_dir,
    staged_output_dir,
    write_manifest,
)
from scenarios.catalogue import ScenarioError, load_scenario, parse_scenario

TINY_SWEEP = {
    "name": "t",
    "scenarios": ["stop_and_go"],
    "seeds": [3],
    "policies": ["odn"],
    "frames": 3,
    "size": "160x96",
}


def _user_dir(path: Path) -> Path:
    """A folder of a user's own: two files flowdet must never touch."""
    path.mkdir(parents=True)
    (path / "thesis.tex").write_text("years of work")
    (path / "data.csv").write_text("1,2,3")
    return path


def _untouched(path: Path) -> bool:
    return (
        sorted(p.name for p in path.iterdir()) == ["data.csv", "thesis.tex"]
        and (path / "thesis.tex").read_text() == "years of work"
    )


# --- 1. one output rule -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        ["run", "stop_and_go", "--frames", "2"],
        ["run", "stop_and_go", "--frames", "2", "--overwrite"],
        ["render", "stop_and_go", "--frames", "2", "--overwrite"],
        ["compare", "stop_and_go", "--frames", "2"],
        ["eval-detector", "--frames", "2"],
        ["experiment", "table3", "--frames", "2"],
        ["dataset", "--frames", "2", "--overwrite"],
        ["sweep", "SPEC"],
        ["test-scenarios", "--frames", "2"],
        ["train-detector", "--model", "tiny", "--max-images", "2"],
    ],
)
def test_no_command_writes_into_or_deletes_a_folder_it_did_not_make(tmp_path, capsys, command):
    target = _user_dir(tmp_path / "mine")
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(TINY_SWEEP))
    argv = [str(spec) if a == "SPEC" else a for a in command] + ["--out", str(target)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(target) in err and "Traceback" not in err
    assert _untouched(target)


@pytest.mark.parametrize("out", [".", "..", "/"])
def test_the_working_directory_its_parents_and_root_are_refused(tmp_path, monkeypatch, capsys, out):
    work = _user_dir(tmp_path / "work")
    monkeypatch.chdir(work)
    for argv in (
        ["run", "stop_and_go", "--frames", "2", "--overwrite", "--out", out],
        ["render", "stop_and_go", "--frames", "2", "--overwrite", "--out", out],
    ):
        assert main(argv) == 2
        assert "choose a folder of its own" in capsys.readouterr().err
    assert _untouched(work)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no stray stage beside it


def test_overwrite_replaces_only_flowdet_folders_and_stale_stages_go(tmp_path):
    out = tmp_path / "result"
    with staged_output_dir(out, command="render") as stage:
        (stage / "a.txt").write_text("first")
    assert read_manifest(out)["command"] == "render"
    with pytest.raises(OutputDirError, match="not empty"):
        with staged_output_dir(out):
            pass
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".result.partial-{dead}-0000abcd"  # as a kill -9 leaves it: named, with its manifest
    stale.mkdir()
    write_manifest(stale, "render")
    (stale / "big.npy").write_bytes(b"0" * 1000)
    with staged_output_dir(out, overwrite=True, command="render") as stage:
        (stage / "b.txt").write_text("second")
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "b.txt"]) and not stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]
    foreign = _user_dir(tmp_path / "foreign")
    with pytest.raises(OutputDirError, match="not written by flowdet"):
        with staged_output_dir(foreign, overwrite=True):
            pass
    assert _untouched(foreign)


def test_resumable_commands_resume_their_own_folder_and_refuse_others(tmp_path):
    own = resumable_output_dir(tmp_path / "sweep", "sweep")
    assert resumable_output_dir(own, "sweep") == own and read_manifest(own)["command"] == "sweep"
    with pytest.raises(OutputDirError, match="written by flowdet sweep, not test-scenarios"):
        resumable_output_dir(own, "test-scenarios")
    with pytest.raises(OutputDirError, match="not written by flowdet"):
        resumable_output_dir(_user_dir(tmp_path / "user"), "sweep")


# --- 1b. the rule when the result is moved in, and for files ------------------------------------


def _umask_mode() -> int:
    """0o666 less this process's umask (0o644 under umask 022)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _dot_entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_folder_that_appears_while_a_command_runs_is_never_deleted(tmp_path):
    for overwrite in (False, True):
        out = tmp_path / f"out_{overwrite}"
        with pytest.raises(OutputDirError, match=re.escape(str(out))):
            with staged_output_dir(out, overwrite=overwrite, command="render") as stage:
                (stage / "result.txt").write_text("new")
                _user_dir(out)  # made by someone else while the command ran
        assert _untouched(out)
    assert _dot_entries(tmp_path) == []  # no stage, no lock file left


HOLDER = """
import sys
from flowdet_plugin.export.staging import output_lock
with output_lock(sys.argv[1]):  # as a sweep, or another command writing there, holds it
    print("held", flush=True)
    sys.stdin.readline()
"""


def test_a_target_in_use_by_another_flowdet_process_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    with staged_output_dir(out, command="render") as stage:
        (stage / "result.txt").write_text("first")
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline() == b"held\n"
        with pytest.raises(OutputDirError, match=rf"{re.escape(str(out))} is in use by another flowdet process"):
            with staged_output_dir(out, overwrite=True):
                pass
        assert main(["run", "stop_and_go", "--frames", "2", "--overwrite", "--out", str(out)]) == 2
        assert f"output {out} is in use by another flowdet process (pid {holder.pid})" in capsys.readouterr().err
    finally:
        holder.communicate(b"\n", timeout=30)
    assert (out / "result.txt").read_text() == "first" and _dot_entries(tmp_path) == []


KILLED_BETWEEN_MOVES = """
import os, signal, sys
from pathlib import Path
from flowdet_plugin.export.staging import staged_output_dir

moves, rename = [], Path.rename
def killed_at_the_second(self, target):
    moves.append(self)
    if len(moves) == 2:  # the earlier result moved aside, the new one not yet in place
        os.kill(os.getpid(), signal.SIGKILL)
    return rename(self, target)
Path.rename = killed_at_the_second
with staged_output_dir(Path(sys.argv[1]), overwrite=True, command="render") as stage:
    (stage / "result.txt").write_text("new")
"""


def test_an_overwrite_killed_between_its_two_moves_keeps_the_earlier_result(tmp_path):
    out = tmp_path / "out"
    with staged_output_dir(out, command="render") as stage:
        (stage / "result.txt").write_text("old")
    killed = subprocess.run([sys.executable, "-c", KILLED_BETWEEN_MOVES, str(out)], capture_output=True)
    assert killed.returncode == -9 and not out.exists()
    with pytest.raises(OutputDirError, match="not empty"):  # the next run puts the earlier result back
        with staged_output_dir(out, command="render"):
            pass
    assert (out / "result.txt").read_text() == "old"
    with staged_output_dir(out, overwrite=True, command="render") as stage:
        (stage / "result.txt").write_text("newer")
    assert (out / "result.txt").read_text() == "newer" and _dot_entries(tmp_path) == []


def test_only_flowdet_stages_are_reaped(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lookalike = _user_dir(tmp_path / f".out.partial-{dead.stdout.strip()}-deadbeef")  # a stage's name, no manifest
    with staged_output_dir(tmp_path / "out", command="render"):
        pass
    assert _untouched(lookalike)


def test_an_invalid_policy_creates_nothing(tmp_path, monkeypatch, capsys):
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert main(["run", "stop_and_go", "--frames", "2", "--no-video", "--policy", "../../../X/a/b"]) == 2
    assert "policy: unknown '../../../X/a/b'" in capsys.readouterr().err
    assert main(["compare", "stop_and_go", "--frames", "2", "--policies", "../X", "--out", "new/out"]) == 2
    assert "policy: unknown '../X'" in capsys.readouterr().err
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["a", "a/b", "a/b/c"]


def test_weights_files_get_the_mode_of_any_new_file(tmp_path):
    import torch
    from safetensors.torch import save_file

    from flowdet_plugin.common.atomic import atomic_write

    path = tmp_path / "w.safetensors"
    atomic_write(path, lambda tmp: save_file({"a": torch.zeros(2)}, str(tmp)))  # safetensors alone writes 0o600
    assert stat.S_IMODE(path.stat().st_mode) == _umask_mode()


def test_train_policy_replaces_only_its_own_files_and_never_the_shipped_one(tmp_path, monkeypatch, capsys):
    from flowdet_plugin.cli import build_parser
    from flowdet_plugin.selection.reinforce import POLICY_WEIGHTS, is_policy_file

    monkeypatch.chdir(Path(__file__).parents[2])  # the repository root
    default = build_parser().parse_args(["train-policy", "--seed", "10000"]).out
    assert Path(default).resolve() != POLICY_WEIGHTS.resolve() and "reinforce.safetensors" in default
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "policy.safetensors"
    mine.write_text("my notes")
    train = ["train-policy", "--seed", "10000", "--frames", "2", "--episodes", "1"]
    for extra, why in (([], "exists; pass --overwrite"), (["--overwrite"], "was not written by flowdet")):
        assert main([*train, "--out", str(mine), *extra]) == 2
        assert f"output file {mine} {why}" in capsys.readouterr().err
    assert mine.read_text() == "my notes"
    fresh = tmp_path / "new" / "policy.safetensors"
    assert main([*train, "--out", str(fresh)]) == 0 and is_policy_file(fresh)
    assert stat.S_IMODE(fresh.stat().st_mode) == _umask_mode()
    assert main([*train, "--out", str(fresh)]) == 2
    assert main([*train, "--out", str(fresh), "--overwrite"]) == 0 and is_policy_file(fresh)
    assert _dot_entries(fresh.parent) == [] and sorted(p.name for p in tmp_path.iterdir()) == [
        "new",
        "policy.safetensors",
    ]


def test_export_onnx_replaces_only_its_own_files(tmp_path, capsys):
    import onnx
    from onnx import TensorProto, helper

    model, layout = tmp_path / "mine.onnx", tmp_path / "mine.layout.json"
    layout.write_text('{"my": "layout"}')  # a user's own declaration, beside no model yet
    for extra in ([], ["--overwrite"]):
        assert main(["export-onnx", "--out", str(model), *extra]) == 2
        assert str(layout) in capsys.readouterr().err
    assert layout.read_text() == '{"my": "layout"}' and not model.exists()
    from flowdet_plugin.detectors.onnx_adapter import _mark_as_flowdet, is_flowdet_export
    from flowdet_plugin.export.staging import check_output_files, staged_output_files

    value = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g", [value], [value])
    files = [tmp_path / "new.onnx", tmp_path / "new.layout.json"]
    with staged_output_files(files, False, written_by_flowdet=is_flowdet_export, command="export-onnx") as stage:
        onnx.save(helper.make_model(graph), str(stage / "new.onnx"))
        (stage / "new.layout.json").write_text("{}")
        os.chmod(stage / "new.onnx", 0o600)  # as a writer through tempfile leaves it
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {_umask_mode()} and not is_flowdet_export(files[0])
    with pytest.raises(OutputDirError, match="was not written by flowdet"):
        check_output_files(files, True, is_flowdet_export)
    _mark_as_flowdet(files[0])  # what export_onnx does to every model it writes
    with pytest.raises(OutputDirError, match="exists; pass --overwrite"):
        check_output_files(files, False, is_flowdet_export)
    check_output_files(files, True, is_flowdet_export)  # its own: replaceable
    assert _dot_entries(tmp_path) == []


# --- 2. run keys from content -------------------------------------------------------------------


def test_run_keys_follow_the_scenario_content_and_the_weights(tmp_path, monkeypatch):
    from flowdet_plugin.sweep import keys
    from flowdet_plugin.sweep.spec import SweepSpec

    path = tmp_path / "mine.yaml"
    data = load_scenario("lead_brake").model_dump(mode="json")
    path.write_text(yaml.safe_dump(data))
    spec = SweepSpec.model_validate({**TINY_SWEEP, "scenarios": [str(path)], "size": None, "kind": "closed_loop"})
    first = keys.keyed_tasks(spec.tasks())
    assert keys.keyed_tasks(spec.tasks()) == first
    for section, field, value in (
        ("criteria", "min_ttc_s", 99.0),
        ("camera", "hfov_deg", 60.0),
        ("sensor", "noise_sigma", 3.0),
    ):
        edited = json.loads(json.dumps(data))
        edited[section][field] = value
        path.write_text(yaml.safe_dump(edited))
        assert keys.keyed_tasks(spec.tasks())[0][0] != first[0][0], f"{section}.{field}"
    path.write_text(yaml.safe_dump(data))
    monkeypatch.setattr(keys, "weights_used", lambda policy, actions: {"tiny": "another digest"})
    assert keys.keyed_tasks(spec.tasks())[0][0] != first[0][0]


def test_a_sweep_spec_takes_scenario_paths_from_its_own_folder(tmp_path, monkeypatch):
    from flowdet_plugin.sweep.spec import load_sweep_spec

    folder = tmp_path / "project"
    folder.mkdir()
    (folder / "road.yaml").write_text(yaml.safe_dump(load_scenario("cruise").model_dump(mode="json")))
    (folder / "sweep.yaml").write_text(yaml.safe_dump({**TINY_SWEEP, "scenarios": ["road.yaml", "stop_and_go"]}))
    monkeypatch.chdir(tmp_path)
    spec = load_sweep_spec("project/sweep.yaml")
    assert Path(spec.scenarios[0]).resolve() == (folder / "road.yaml").resolve() and spec.scenarios[1] == "stop_and_go"


# --- 4. the operating point follows the camera --------------------------------------------------


def test_the_default_operating_point_holds_odn_load_at_any_fps_and_warns_when_nothing_trades():
    from flowdet_plugin.selection.operating_point import operating_setup

    at15 = operating_setup(15.0).point
    assert at15.platform_scale == 24.0 and at15.loads == {
        "odn": pytest.approx(0.8963, abs=1e-4),
        "hybrid": pytest.approx(1.0892, abs=1e-4),
    }
    for fps in (10.0, 20.0, 30.0):
        point = operating_setup(fps).point
        assert point.loads == pytest.approx(at15.loads, abs=1e-4) and point.warning is None and point.source == "camera"
    slow = operating_setup(20.0, platform_scale=24.0).point
    assert slow.source == "given" and slow.loads["odn"] > 1.0 and "no action keeps up" in slow.warning
    fast = operating_setup(15.0, platform_scale=4.0).point
    assert max(fast.loads.values()) < 1.0 and "nothing to trade" in fast.warning


@pytest.mark.slow
def test_a_20fps_scenario_run_states_its_loads_and_stays_stable(tmp_path, capsys):
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.runs.run import run_scenario

    path = tmp_path / "fast_camera.yaml"
    data = load_scenario("stop_and_go").model_dump(mode="json")
    data["camera"].update(fps=20.0, width=160, height=96)
    path.write_text(yaml.safe_dump(data))
    summary = run_scenario(
        RunConfig(scenario=str(path), frames=20, policy="odn", scheduler="fifo", video=False), tmp_path / "run"
    )
    point = summary["operating_point"]
    assert (
        point["platform_scale"] == 18.0
        and point["loads"]["odn"] == pytest.approx(0.8963, abs=1e-4)
        and point["warning"] is None
    )
    assert summary["queue"]["max"] < 1.0  # ODN alone keeps up at 20 fps, as at 15
    assert "queue load a/b" in capsys.readouterr().err
    slow = run_scenario(
        RunConfig(
            scenario=str(path),
            frames=20,
            policy="odn",
            actions="paper",
            scheduler="fifo",
            video=False,
            platform_scale=24.0,
        ),
        tmp_path / "slow",
    )
    assert "no action keeps up" in slow["operating_point"]["warning"] and slow["queue"]["final"] > 5.0


# --- 5. bad values ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "section, field, value",
    [
        ("camera", "mount", [float("nan"), 0.0, 1.4]),
        ("camera", "far", float("inf")),
        (None, "duration", float("inf")),
        ("ego", "initial_speed", float("nan")),
        ("sensor", "noise_sigma", float("nan")),
    ],
)
def test_non_finite_numbers_in_a_scenario_are_named(section, field, value):
    data = load_scenario("cruise").model_dump(mode="json")
    (data[section] if section else data)[field] = value
    with pytest.raises(ScenarioError, match=rf"{field}.*finite"):
        parse_scenario(yaml.safe_dump(data), "my.yaml")


def test_non_finite_numbers_on_the_command_line_are_named(capsys):
    assert main(["run", "stop_and_go", "--V", "nan", "--out", "/nonexistent/x"]) == 2
    assert "V: Input should be a finite number" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command",
    [
        ["run", "stop_and_go", "--frames", "2"],
        ["render", "stop_and_go", "--frames", "2"],
        ["compare", "stop_and_go", "--frames", "2"],
        ["eval-detector", "--frames", "2"],
        ["experiment", "table3"],
        ["dataset"],
        ["sweep", "SPEC"],
        ["test-scenarios"],
        ["train-detector", "--model", "tiny"],
    ],
)
def test_an_unwritable_out_is_one_line_and_status_2(tmp_path, capsys, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(TINY_SWEEP))
    argv = [str(spec) if a == "SPEC" else a for a in command] + ["--out", str(blocker / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(blocker / "out") in err[0] and err[0].startswith("flowdet: error:")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_a_read_only_out_is_one_line(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    assert main(["run", "stop_and_go", "--frames", "2", "--out", str(locked / "out")]) == 2
    assert "not writable" in capsys.readouterr().err


def test_damaged_tensor_bytes_are_caught_on_load(tmp_path):
    from flowdet_plugin.detectors.model import WEIGHTS_DIR
    from flowdet_plugin.detectors.weights import WeightsError, load_network
    from flowdet_plugin.selection.reinforce import POLICY_WEIGHTS, load_policy

    for source in (WEIGHTS_DIR / "tiny.safetensors", POLICY_WEIGHTS):
        raw = bytearray(source.read_bytes())
        header = 8 + int.from_bytes(raw[:8], "little")
        raw[header + (len(raw) - header) // 2] ^= 0xFF  # one byte in the middle of the tensor data; the header intact
        damaged = tmp_path / source.name
        damaged.write_bytes(bytes(raw))
        loader = load_network if source.parent == WEIGHTS_DIR else load_policy
        with pytest.raises((WeightsError, ValueError), match=rf"{damaged.name}.*does not match its digest"):
            loader(damaged)
    load_network(WEIGHTS_DIR / "tiny.safetensors")
    load_policy(POLICY_WEIGHTS)


# --- 6. the small items -------------------------------------------------------------------------


def test_the_small_items(tmp_path, capsys):
    from flowdet_plugin.export.preview import PreviewWriter
    from flowdet_plugin.selection.config import DEFAULT_RUN_V, FUNCTION_V, TIMELY_V

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert (
        f"(default {TIMELY_V:g} for lyapunov_timely, {FUNCTION_V:g} for lyapunov_function, {DEFAULT_RUN_V:g} for the "
        "others; the paper's is 90)" in " ".join(capsys.readouterr().out.split())
    )
    assert main(["test-scenarios", "--seed", "20000"]) == 2
    assert capsys.readouterr().err.startswith("flowdet: error: seeds: sweeps evaluate")
    assert main(["run", "--size", "0x0"]) == 2
    assert "width and height must be 1..4096 px, got 0x0" in capsys.readouterr().err
    assert main(["run", "--size", "big"]) == 2
    assert "expected WIDTHxHEIGHT in pixels" in capsys.readouterr().err
    import imageio.v2 as imageio

    writer = PreviewWriter(tmp_path / "odd.mp4", 15.0)
    image = np.full((21, 33, 3), 200, np.uint8)
    for _ in range(3):
        writer.add_image(image)
    writer.close()
    assert imageio.get_reader(str(tmp_path / "odd.mp4")).get_meta_data()["size"] == (34, 22)
    assert "33x21 padded to 34x22" in capsys.readouterr().err


def test_a_user_yaml_run_is_named_after_its_scenario(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "deep" / "folder"
    folder.mkdir(parents=True)
    data = load_scenario("cruise").model_dump(mode="json")
    data.update(name="my road <v2>")
    data["camera"].update(width=160, height=96)
    (folder / "road.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)
    assert main(["run", "deep/folder/road.yaml", "--frames", "2", "--no-video"]) == 0
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["run_my_road_v2_lyapunov"]


def test_named_platforms_and_an_fps_override():
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.selection.operating_point import operating_setup

    cpu30 = operating_setup(30.0, platform="paper-cpu").point
    assert (
        cpu30.loads == {"odn": pytest.approx(0.834, abs=1e-3), "hybrid": pytest.approx(1.096, abs=1e-3)}
        and cpu30.warning is None
    )
    assert cpu30.platform == "paper-cpu" and cpu30.source == "platform" and cpu30.platform_scale == 1.0
    assert (
        "nothing to trade" in operating_setup(15.0, platform="paper-cpu").point.warning
    )  # the paper's CPU at 15 fps keeps up
    gpu = operating_setup(30.0, platform="paper-gpu").point
    assert gpu.loads["odn"] == pytest.approx(gpu.loads["hybrid"], abs=1e-3)  # b was set to the GPU's own times
    with pytest.raises(ValueError, match="platform: expected one of"):
        operating_setup(15.0, platform="tpu")
    spec = RunConfig(scenario="cruise", fps=30.0).scenario_spec()
    assert spec.camera.fps == 30.0 and spec.frame_count == 2 * RunConfig(scenario="cruise").scenario_spec().frame_count
