"""The FMU driving function (closedloop/fmu.py) on a real FMU: a tiny AEB built here with pythonfmu."""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from flowdet_plugin.closedloop.contract import (
    Command,
    DetectedObject,
    Dimension3,
    EgoMotion,
    FunctionError,
    FunctionSpec,
    Vector3,
)
from flowdet_plugin.closedloop.fmu import FmuFunction
from flowdet_plugin.closedloop.functions import FmuFunctionConfig, make_function, resolve_function

AEB_FMU = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
DISCRETE, TUNABLE = Fmi2Variability.discrete, Fmi2Variability.tunable


class AebFmu(Fmi2Slave):
    """Brakes at -6 m/s^2 when gap / closing speed < ttc_brake, warns below twice that."""

    author = "flowdet tests"
    description = "A tiny AEB"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ego_speed = self.gap = self.rel_velocity = 0.0
        self.valid = False
        self.n_objects = 0
        self.ttc_brake = 1.5
        self.fail_after = -1.0
        self.a_req = self.time_out = 0.0
        self.fcw = self.aeb = False
        self.brake_level = 0
        self.register_variable(Real("ego_speed", causality=IN))
        self.register_variable(Real("gap", causality=IN))
        self.register_variable(Real("rel_velocity", causality=IN))
        self.register_variable(Boolean("valid", causality=IN, variability=DISCRETE))
        self.register_variable(Integer("n_objects", causality=IN, variability=DISCRETE))
        self.register_variable(Real("ttc_brake", causality=PAR, variability=TUNABLE))
        self.register_variable(Real("fail_after", causality=PAR, variability=TUNABLE))
        self.register_variable(Real("a_req", causality=OUT))
        self.register_variable(Real("time_out", causality=OUT))
        self.register_variable(Boolean("fcw", causality=OUT, variability=DISCRETE))
        self.register_variable(Boolean("aeb", causality=OUT, variability=DISCRETE))
        self.register_variable(Integer("brake_level", causality=OUT, variability=DISCRETE))

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fail_after <= current_time:
            raise RuntimeError("told to fail")
        closing = -self.rel_velocity
        ttc = self.gap / closing if self.valid and closing > 0.0 else float("inf")
        self.fcw = ttc < 2.0 * self.ttc_brake
        self.aeb = ttc < self.ttc_brake
        self.a_req = -6.0 if self.aeb else 0.0
        self.brake_level = 2 if self.aeb else 0
        self.time_out = current_time + step_size
        return True
'''

INPUTS = {
    "ego_speed": "ego.speed",
    "gap": "objects[0].position.x",
    "rel_velocity": "objects[0].velocity.x",
    "valid": "objects[0].valid",
    "n_objects": "objects.count",
}
OUTPUTS = {"acceleration": "a_req", "fcw": "fcw", "braking": "aeb"}
TICK = 0.05


@pytest.fixture(scope="module")
def aeb_fmu(tmp_path_factory) -> Path:
    """The AEB above as an FMI 2.0 co-simulation FMU, built by ``python -m pythonfmu build``."""
    from pythonfmu.builder import FmuBuilder
    from pythonfmu.osutil import get_platform

    if not FmuBuilder.has_binary():
        pytest.skip(f"pythonfmu ships no FMU binary for this platform ({get_platform()}): it cannot build one here")
    folder = tmp_path_factory.mktemp("fmu")
    (folder / "aeb_fmu.py").write_text(textwrap.dedent(AEB_FMU))
    built = subprocess.run(
        [sys.executable, "-B", "-m", "pythonfmu", "build", "-f", "aeb_fmu.py", "-d", str(folder)],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert built.returncode == 0, f"pythonfmu build failed:\n{built.stdout}\n{built.stderr}"
    fmu = folder / "AebFmu.fmu"
    assert fmu.is_file(), f"pythonfmu build wrote no {fmu.name}: {sorted(p.name for p in folder.iterdir())}"
    return fmu


def _config(fmu: Path, **update) -> FmuFunctionConfig:
    return FmuFunctionConfig(**{"fmu": fmu.name, "inputs": INPUTS, "outputs": OUTPUTS, **update})


def _open(fmu: Path, **update) -> FmuFunction:
    return FmuFunction(_config(fmu, **update), fmu)


def _ego(speed: float = 20.0) -> EgoMotion:
    return EgoMotion(speed=speed, acceleration=0.0, yaw_rate=0.0, lane=1, set_speed=speed, length=5.0, width=2.0)


def _object(x: float, vx: float | None, *, id: int = 1) -> DetectedObject:
    return DetectedObject(
        id=id,
        existence_probability=0.9,
        measurement_time=0.0,
        position=Vector3(x, 0.0),
        position_std=Vector3(0.5, 0.2),
        velocity=None if vx is None else Vector3(vx, 0.0),
        velocity_std=None if vx is None else Vector3(0.5, 0.2),
        dimension=Dimension3(None, 1.8, 1.5),
    )


def _spec(**params) -> FunctionSpec:
    return FunctionSpec(name="unit", tick_s=TICK, params=params)


def test_fmu_brakes_when_close_and_not_when_far(aeb_fmu):
    with _open(aeb_fmu) as function:
        assert function.level == "tracks"
        function.reset(_spec())
        assert function.step(0.0, _ego(), []) == Command(0.0, False, False)  # nothing ahead
        assert function.step(TICK, _ego(), [_object(100.0, -10.0)]) == Command(0.0, False, False)  # TTC 10 s
        assert function.step(2 * TICK, _ego(), [_object(25.0, -10.0)]) == Command(0.0, True, False)  # TTC 2.5 s
        assert function.step(3 * TICK, _ego(), [_object(10.0, -10.0)]) == Command(-6.0, True, True)  # TTC 1 s
        assert function.step(4 * TICK, _ego(), [_object(10.0, 2.0)]) == Command(0.0, False, False)  # opening


def test_fmu_sees_the_nearest_object_first_and_zero_for_what_is_missing(aeb_fmu):
    with _open(aeb_fmu) as function:
        function.reset(_spec())
        near, far = _object(10.0, -10.0, id=7), _object(60.0, 0.0, id=3)
        assert function.step(0.0, _ego(), [far, near]).braking  # objects[0] is the nearer one
        # a detection has no velocity: its velocity.x feeds 0, so it is not closing
        assert function.step(TICK, _ego(), [_object(10.0, None)]) == Command(0.0, False, False)


def test_fmu_steps_tick_by_tick_up_to_t(aeb_fmu):
    outputs = {**OUTPUTS, "acceleration": "time_out"}  # time_out: the FMU's time at the end of its step
    with _open(aeb_fmu, outputs=outputs) as function:
        function.reset(_spec())
        for k in range(1, 4):
            assert math.isclose(function.step(k * TICK, _ego(), []).acceleration, k * TICK)
        with pytest.raises(FunctionError, match="not after the last one"):
            function.step(3 * TICK, _ego(), [])


def test_fmu_params_are_start_values(aeb_fmu):
    ttc_08 = [_object(8.0, -10.0)]
    with _open(aeb_fmu) as function:
        function.reset(_spec())
        assert function.step(0.0, _ego(), ttc_08) == Command(-6.0, True, True)
    with _open(aeb_fmu, params={"ttc_brake": 0.5}) as function:
        function.reset(_spec(ttc_brake=0.5))
        assert function.step(0.0, _ego(), ttc_08) == Command(0.0, True, False)


def test_fmu_integer_output_is_a_flag_over_one_half(aeb_fmu):
    with _open(aeb_fmu, outputs={"acceleration": "a_req", "braking": "brake_level"}) as function:
        function.reset(_spec())
        assert function.step(0.0, _ego(), [_object(10.0, -10.0)]) == Command(-6.0, False, True)
        assert function.step(TICK, _ego(), []) == Command(0.0, False, False)


def test_fmu_failing_step_is_a_function_error(aeb_fmu, caplog):
    with _open(aeb_fmu, params={"fail_after": 0.0}) as function:
        function.reset(_spec())
        function.step(0.0, _ego(), [])  # the first step spans [-tick, 0]: before fail_after
        with pytest.raises(FunctionError, match=r"^fmu AebFmu.fmu: doStep at t=0.050 s failed"):
            function.step(TICK, _ego(), [])
        folder = function.folder
        with caplog.at_level(logging.WARNING, logger="flowdet_plugin.closedloop.fmu"):
            function.reset(_spec(fail_after=-1.0))  # the next run: the Fatal instance is given up, not freed
        assert "a call returned Fatal; the instance is left unfreed" in caplog.text
        assert function.step(0.0, _ego(), [_object(10.0, -10.0)]).braking  # a fresh instance runs
    assert not folder.exists()
    with pytest.raises(FunctionError, match="step before reset"):
        _open(aeb_fmu).step(0.0, _ego(), [])


FAIL_AND_COLLECT = """
import gc, sys
from pathlib import Path
from flowdet_plugin.closedloop.contract import EgoMotion, FunctionError, FunctionSpec
from flowdet_plugin.closedloop.fmu import FmuFunction
from flowdet_plugin.closedloop.functions import FmuFunctionConfig

fmu = Path(sys.argv[1])
inputs = {"ego_speed": "ego.speed"}
config = FmuFunctionConfig(fmu=fmu.name, inputs=inputs, outputs={"acceleration": "a_req"}, params={"fail_after": 0.0})
ego = EgoMotion(speed=20.0, acceleration=0.0, yaw_rate=0.0, lane=1, set_speed=20.0, length=5.0, width=2.0)
for _ in range(2):
    with FmuFunction(config, fmu) as function:
        function.reset(FunctionSpec(name="unit", tick_s=0.05, params={}))
        function.step(0.0, ego, [])
        try:
            function.step(0.05, ego, [])
        except FunctionError:
            pass
        else:
            sys.exit("the step did not fail")
    gc.collect()
print("ok")
"""


def test_fmu_failing_step_leaves_the_interpreter_sound(aeb_fmu):
    """A step whose Python raises, then close and a collection, under the debug allocator (``-X dev``: freed
    memory is overwritten), in a child process. Freeing pythonfmu's instance after its Fatal status (or
    terminating it) uses and drops objects it has already dropped: the child then dies of a segfault."""
    done = subprocess.run(
        [sys.executable, "-X", "dev", "-X", "faulthandler", "-c", FAIL_AND_COLLECT, str(aeb_fmu)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stdout, done.stderr[-3000:])


BAD_ENTRIES = [  # (id, what the configuration changes, what the error says)
    ("unknown-variable", {"inputs": {**INPUTS, "gapp": "t"}}, "inputs 'gapp' <- 't': no variable 'gapp' in the FMU"),
    (
        "input-causality",
        {"inputs": {**INPUTS, "a_req": "ego.speed"}},
        "inputs 'a_req' <- 'ego.speed': variable 'a_req' has causality output; it must be input",
    ),
    (
        "unknown-object-field",
        {"inputs": {**INPUTS, "gap": "objects[0].positon.x"}},
        "inputs 'gap' <- 'objects[0].positon.x': unknown object field 'positon.x'",
    ),
    (
        "unknown-vector-axis",
        {"inputs": {**INPUTS, "gap": "objects[0].dimension.x"}},
        "unknown object field 'dimension.x'",
    ),
    (
        "unknown-ego-field",
        {"inputs": {**INPUTS, "ego_speed": "ego.velocity"}},
        "inputs 'ego_speed' <- 'ego.velocity': unknown ego field 'velocity'",
    ),
    ("unknown-source", {"inputs": {**INPUTS, "gap": "lead.x"}}, "inputs 'gap' <- 'lead.x': unknown source"),
    ("no-acceleration", {"outputs": {"fcw": "fcw", "braking": "aeb"}}, "outputs: no 'acceleration' entry"),
    ("unknown-output", {"outputs": {**OUTPUTS, "accel": "a_req"}}, "outputs 'accel' -> 'a_req': unknown output"),
    (
        "output-causality",
        {"outputs": {**OUTPUTS, "fcw": "gap"}},
        "outputs 'fcw' -> 'gap': variable 'gap' has causality input; it must be output",
    ),
    (
        "acceleration-not-real",
        {"outputs": {**OUTPUTS, "acceleration": "aeb"}},
        "outputs 'acceleration' -> 'aeb': variable 'aeb' is a Boolean; it must be a Real",
    ),
    (
        "param-causality",
        {"params": {"gap": 1.0}},
        "params 'gap' = 1.0: variable 'gap' has causality input; it must be parameter",
    ),
    ("param-type", {"params": {"ttc_brake": "soon"}}, "params 'ttc_brake' = 'soon': a real variable needs a number"),
]


@pytest.mark.parametrize("update, message", [pytest.param(u, m, id=i) for i, u, m in BAD_ENTRIES])
def test_fmu_bad_mapping_entry_is_a_one_line_error(aeb_fmu, update, message):
    with pytest.raises(ValueError) as raised:
        _open(aeb_fmu, **update)
    text = str(raised.value)
    assert text.startswith("fmu AebFmu.fmu: ") and message in text and "\n" not in text, text


def _variant(fmu: Path, folder: Path, *, xml=lambda text: text, drop: str | None = None) -> Path:
    """A copy of the FMU with its modelDescription.xml edited and a member dropped."""
    out = folder / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            if drop is not None and item.filename.startswith(drop):
                continue
            data = src.read(item)
            dst.writestr(item, xml(data.decode()).encode() if item.filename == "modelDescription.xml" else data)
    return out


def test_fmu_without_cosimulation_or_binary_is_refused(aeb_fmu, tmp_path):
    model_exchange = _variant(aeb_fmu, tmp_path, xml=lambda s: s.replace("<CoSimulation", "<ModelExchange"))
    with pytest.raises(ValueError, match=r"fmu AebFmu.fmu: no co-simulation interface \(model exchange only\)"):
        FmuFunction(_config(aeb_fmu), model_exchange)
    no_linux = _variant(aeb_fmu, tmp_path, drop="binaries/linux64/")
    with pytest.raises(ValueError, match=r"no binaries/linux64/AebFmu.so for this platform \(it has: win64\)"):
        FmuFunction(_config(aeb_fmu), no_linux)
    not_zip = tmp_path / "broken.fmu"
    not_zip.write_bytes(b"not an FMU")
    with pytest.raises(ValueError, match="not an FMU"):
        FmuFunction(_config(aeb_fmu), not_zip)


def test_fmu_that_does_not_validate_still_runs(aeb_fmu, tmp_path, caplog):
    """pythonfmu marks a Boolean without a variability continuous, which FMI forbids: read, warned, run."""
    loose = _variant(aeb_fmu, tmp_path, xml=lambda s: s.replace('variability="discrete"', 'variability="continuous"'))
    with caplog.at_level(logging.WARNING, logger="flowdet_plugin.closedloop.fmu"):
        function = FmuFunction(_config(aeb_fmu), loose)
    assert "does not validate" in caplog.text
    with function:
        function.reset(_spec())
        assert function.step(0.0, _ego(), [_object(10.0, -10.0)]).braking


def test_fmu_temporary_folder_is_gone_after_close(aeb_fmu):
    function = _open(aeb_fmu)
    assert function.folder is None  # opening reads the archive; the first reset extracts it
    function.reset(_spec())
    folder = function.folder
    assert folder.is_dir() and (folder / "modelDescription.xml").is_file()
    function.step(0.0, _ego(), [_object(10.0, -10.0)])
    function.reset(_spec())  # the next run: a fresh instance from the same folder
    assert function.folder == folder
    assert function.step(0.0, _ego(), []) == Command(0.0, False, False)
    function.close()
    assert function.folder is None and not folder.exists()
    assert not any(str(p).startswith(str(folder)) for p in sys.path)  # pythonfmu's import path is dropped too
    function.close()  # twice is harmless
    function.reset(_spec())  # and a closed function can run again, from a new folder
    again = function.folder
    assert again != folder and function.step(0.0, _ego(), [_object(10.0, -10.0)]).braking
    del function  # collected: its finalizer removes the folder
    assert not again.exists()


def test_make_function_builds_the_fmu(aeb_fmu):
    config, location = resolve_function(_config(aeb_fmu, level="detections"), base=aeb_fmu.parent, where="test")
    assert location == str(aeb_fmu) and config.sha256
    function, level = make_function(config, location)
    assert isinstance(function, FmuFunction) and level == "detections" == function.level
    with function:
        function.reset(_spec())
        assert function.step(0.0, _ego(), [_object(10.0, -10.0)]) == Command(-6.0, True, True)


@pytest.mark.slow
def test_fmu_drives_a_euro_ncap_case_end_to_end(aeb_fmu, tmp_path):
    """``flowdet test-scenarios euro_ncap_aeb --cases CCRs_20kmh_o100 --perception ground_truth --function
    aeb.yaml``: the FMU is in the loop (its thresholds show in the timings) and the case has a verdict."""
    from flowdet_plugin.protocols.run import run_suite

    (tmp_path / "aeb.fmu").write_bytes(aeb_fmu.read_bytes())
    outputs = "".join(f"\n  {key}: {name}" for key, name in OUTPUTS.items())
    inputs = "".join(f"\n  {name}: {source}" for name, source in INPUTS.items())
    (tmp_path / "aeb.yaml").write_text(f"fmu: aeb.fmu\ninputs:{inputs}\noutputs:{outputs}\n")
    data = run_suite(
        "euro_ncap_aeb",
        tmp_path / "out",
        workers=1,
        cases=["CCRs_20kmh_o100"],
        perceptions=["ground_truth"],
        functions=[str(tmp_path / "aeb.yaml")],
    )
    assert data["counts"]["error"] == 0 and data["counts"]["ok"] == 1, data["counts"]
    assert data["suite"]["functions"]["aeb"]["fmu"] == "aeb.fmu"
    (case,) = data["cases"]
    assert case["name"] == "CCRs_20kmh_o100" and case["function"] == "aeb" and case["function_error"] is None
    assert case["passed"] in (True, False) and case["outcome"] and case["band"]
    # the FMU's own thresholds (brake under 1.5 s TTC, warn under 3 s), not the reference's (warns at 2.6 s)
    assert case["aeb_ttc_s"] is not None and case["aeb_ttc_s"] < 1.5
    assert case["fcw_ttc_s"] is not None and 2.6 < case["fcw_ttc_s"] < 3.0
