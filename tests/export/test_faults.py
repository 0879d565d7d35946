"""The fault suite: real ``flowdet`` processes killed with SIGKILL at several points, then run again.

After each kill nothing that looks complete is half-written (the target folder is absent, or still
the earlier complete one), no process of the killed run is left, and the rerun's results equal an
uninterrupted run's. Small scenes (160x96) keep it fast.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from helpers import small_scenario

from flowdet_plugin.cli import main
from flowdet_plugin.sweep.reaper import descendants
from flowdet_plugin.sweep.tasks import execute

pytestmark = pytest.mark.slow  # every test here needs a real browser, processes or cluster

LAUNCH = "import sys; from flowdet_console import main; sys.exit(main())"
TIMEOUT_S = 120.0


def start(args: list[str], cwd: Path) -> subprocess.Popen:
    log = open(cwd / f"log_{time.monotonic_ns()}.txt", "w")
    return subprocess.Popen(
        [sys.executable, "-c", LAUNCH, *map(str, args)], cwd=cwd, stdout=log, stderr=subprocess.STDOUT
    )


def wait_for(condition, what: str, proc: subprocess.Popen | None = None, timeout: float = TIMEOUT_S) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended (rc {proc.returncode}) before {what}")
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def command_line(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def kill_9(proc: subprocess.Popen) -> set[int]:
    """SIGKILL ``proc`` alone (its children get no signal); the children it had."""
    children = set(descendants(proc.pid))
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return children


def stages(folder: Path, target: str) -> list[Path]:
    return sorted(folder.glob(f".{target}.partial-*"))


def clip_content(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "flowdet-manifest.json"
    }


def test_kill_9_during_render_at_several_points(tmp_path):
    scenario = small_scenario(tmp_path)
    args = ["render", scenario, "--frames", "16"]
    out = tmp_path / "clip"

    def kill_after(frames: int, *extra: str) -> None:
        proc = start([*args, "--out", out, *extra], tmp_path)
        wait_for(
            lambda: any(len(list((s / "frames").glob("*.png"))) >= frames for s in stages(tmp_path, "clip")),
            f"{frames} frames",
            proc,
        )
        kill_9(proc)
        assert len(stages(tmp_path, "clip")) == 1  # the stage the killed process left

    kill_after(1)
    assert not out.exists()  # nothing that looks complete
    assert main([*map(str, args), "--out", str(out)]) == 0
    assert not stages(tmp_path, "clip")  # the stale stage is gone
    reference = clip_content(out)  # an uninterrupted render
    assert len([k for k in reference if k.endswith(".png")]) == 16
    kill_after(10, "--overwrite")
    assert clip_content(out) == reference  # the earlier complete clip, untouched by the killed overwrite
    assert main([*map(str, args), "--out", str(out), "--overwrite"]) == 0
    assert clip_content(out) == reference and not stages(tmp_path, "clip")


def test_kill_9_during_a_run_then_rerun_equals_an_uninterrupted_run(tmp_path):
    scenario = small_scenario(tmp_path)
    args = ["run", scenario, "--frames", "30", "--no-video"]
    assert main([*map(str, args), "--out", str(tmp_path / "reference")]) == 0  # uninterrupted, in this process
    out = tmp_path / "run"
    for delay_s in (0.0, 2.0):  # right as the stage appears, and mid-run
        proc = start([*args, "--out", out], tmp_path)
        wait_for(lambda: bool(stages(tmp_path, "run")), "the stage", proc)
        time.sleep(delay_s)
        kill_9(proc)
        assert not out.exists()
    assert main([*map(str, args), "--out", str(out)]) == 0
    assert not stages(tmp_path, "run")
    assert (out / "frames.jsonl").read_text() == (tmp_path / "reference" / "frames.jsonl").read_text()
    timing = ("wall_ms_per_frame", "frames_per_second")
    strip = lambda p: {k: v for k, v in json.loads(p.read_text()).items() if k not in timing}  # noqa: E731
    assert strip(out / "summary.json") == strip(tmp_path / "reference" / "summary.json")


def test_sigterm_ends_a_run_as_ctrl_c_does_and_leaves_no_stage(tmp_path):
    """``timeout`` and ``kill`` send SIGTERM to flowdet alone: status 143, no stage, no render process left."""
    proc = start(["run", small_scenario(tmp_path), "--no-video", "--out", tmp_path / "run"], tmp_path)
    wait_for(lambda: bool(stages(tmp_path, "run")), "the stage", proc)
    wait_for(lambda: bool(descendants(proc.pid)), "the render process", proc)
    children = set(descendants(proc.pid))
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    wait_for(lambda: not any(alive(pid) for pid in children), "the render process to exit", timeout=20.0)
    assert not (tmp_path / "run").exists() and [p.name for p in tmp_path.glob(".*")] == []
    log = "".join(p.read_text() for p in tmp_path.glob("log_*.txt"))
    assert "interrupted" in log and "Traceback" not in log


def test_kill_9_of_a_sweep_leaves_no_worker_and_resumes_to_the_same_results(tmp_path, capsys):
    spec = tmp_path / "sweep.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "faults",
                "scenarios": [str(small_scenario(tmp_path))],
                "seeds": [3, 4, 5],
                "policies": ["lyapunov"],
                "frames": 20,
            }
        )
    )
    out = tmp_path / "sweep"
    proc = start(["sweep", spec, "--out", out, "--workers", "2"], tmp_path)
    wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1, "the first finished run", proc)
    children = kill_9(proc)
    assert children, "the sweep had started its workers"
    wait_for(lambda: not any(alive(pid) for pid in children), "the killed sweep's workers to exit", timeout=20.0)
    kept = {p.name: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}  # every record is whole JSON
    assert 1 <= len(kept) < 3 and all(r["status"] == "ok" for r in kept.values())
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 0
    assert f"{len(kept)} already done" in capsys.readouterr().out
    records = {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}
    assert len(records) == 3 and all(records[name[:-5]] == rec for name, rec in kept.items())  # kept as they were
    for key, rec in records.items():  # each equals the same run done uninterrupted, in this process
        assert execute(rec["params"], str(tmp_path / "reference" / key))["result"] == rec["result"]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("command", ["render", "run"])  # run: with its render process
def test_ctrl_c_while_starting_or_running_never_prints_a_traceback(tmp_path, command):
    # while the modules import, and while rendering: at the camera's 640x384 a run lasts ~40 s, far past 6 s (at
    # 160x96 a whole run can end within 6 s)
    for delay_s, camera in ((0.3, {}), (6.0, {"width": 640, "height": 384})):
        scenario = str(small_scenario(tmp_path, camera=camera))
        proc = subprocess.Popen(
            [sys.executable, "-c", LAUNCH, command, scenario, "--out", str(tmp_path / "clip")],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_default_sigint,  # as in a terminal, whatever this test runs under (a CI job may ignore SIGINT)
        )
        time.sleep(delay_s)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and "Traceback" not in err and "interrupted" in err
        assert not (tmp_path / "clip").exists() and not stages(tmp_path, "clip")


def test_editing_a_scenarios_criteria_reruns_its_test_and_fails_it(tmp_path, capsys):
    criteria = {"no_collision": True, "min_ttc_s": None}
    scenario = small_scenario(tmp_path, "lead_brake", criteria=criteria, duration=1.4)  # 20 frames: all of it
    argv = ["test-scenarios", str(scenario), "--frames", "20", "--workers", "1", "--out", str(tmp_path / "tests")]
    assert main(argv) == 0
    assert "1/1 passed" in capsys.readouterr().out
    data = yaml.safe_load(scenario.read_text())
    data["criteria"]["min_gap_m"] = 1000.0  # impossible: the lead starts 40 m ahead
    scenario.write_text(yaml.safe_dump(data))
    assert main(argv) == 1
    printed = capsys.readouterr().out
    assert "0 already done" not in printed or "FAIL min_gap" in printed
    assert "FAIL" in printed and "0/1 passed" in printed
    assert len(list((tmp_path / "tests" / "runs").glob("*.json"))) == 2  # the earlier record stays beside it


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_pool_workers_exit_with_their_driver(tmp_path):
    """The watchdog alone: a pool driver killed mid-task takes its idle and busy workers with it."""
    code = (
        "import time, sys\nfrom concurrent.futures import ProcessPoolExecutor\nimport multiprocessing, os\n"
        "from flowdet_plugin.common.processes import exit_with_parent\n"
        "if __name__ == '__main__':\n"
        "    pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context('spawn'), "
        "initializer=exit_with_parent, initargs=(os.getpid(),))\n"
        "    futures = [pool.submit(time.sleep, 300) for _ in range(2)]\n"
        "    print('ready', flush=True)\n    time.sleep(300)\n"
    )
    script = tmp_path / "driver.py"
    script.write_text(code)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    wait_for(lambda: len(descendants(proc.pid)) >= 2, "two workers", proc, timeout=30)
    time.sleep(1.0)
    children = kill_9(proc)
    wait_for(lambda: not any(alive(pid) for pid in children), "the workers to exit", timeout=10)


def test_kill_9_of_a_ray_sweep_leaves_no_ray_process(tmp_path):
    pytest.importorskip("ray")
    spec = tmp_path / "sweep.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "ray_faults",
                "scenarios": [str(small_scenario(tmp_path))],
                "seeds": [3, 4],
                "policies": ["odn"],
                "frames": 200,
            }
        )
    )
    proc = start(["sweep", spec, "--out", tmp_path / "sweep", "--backend", "ray", "--workers", "2"], tmp_path)
    wait_for(
        lambda: any(b"ray_execute" in command_line(pid) for pid in descendants(proc.pid)), "a Ray task to run", proc
    )
    children = kill_9(proc)
    assert len(children) >= 5  # gcs, raylet, agents, workers, the reaper
    wait_for(
        lambda: not any(alive(pid) for pid in children), "every Ray process of the killed sweep to exit", timeout=20.0
    )
