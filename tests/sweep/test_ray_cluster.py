"""Ray on a cluster: flowdet's own packages reach the nodes through the job's runtime_env (py_modules), and a
suite run there matches the local run case for case."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402  (after the skip: ray is optional)

from flowdet_plugin.common.processes import thread_env, worker_threads  # noqa: E402
from flowdet_plugin.protocols.run import run_suite  # noqa: E402
from flowdet_plugin.sweep.backends import PACKAGES, cluster_runtime_env  # noqa: E402

pytestmark = pytest.mark.slow  # every test here needs a real browser, processes or cluster

ROOT = Path(__file__).resolve().parents[2]
CASES = ["CCRs_10kmh_o100", "CCRs_20kmh_o100"]


@pytest.fixture
def cluster():
    """Two nodes of one CPU each on this machine, started here; no driver connected."""
    nodes = Cluster(initialize_head=True, connect=False, head_node_args={"num_cpus": 1})
    try:
        nodes.add_node(num_cpus=1)
        nodes.wait_for_nodes()
        yield nodes
    finally:
        if ray.is_initialized():
            ray.shutdown()
        nodes.shutdown()


def test_cluster_runtime_env_ships_the_packages_with_their_data_and_the_thread_caps():
    env = cluster_runtime_env(3)
    assert env["env_vars"] == thread_env(3)
    assert (
        env["py_modules"]
        == [str(ROOT / name) for name in PACKAGES]
        == [
            str(ROOT / "flowdet_plugin"),
            str(ROOT / "scenarios"),
            str(ROOT / "renderers"),
        ]
    )
    assert "__pycache__/" in env["excludes"] and "*.pyc" in env["excludes"]
    shipped = [p for d in env["py_modules"] for p in Path(d).rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    names = {p.relative_to(ROOT).as_posix() for p in shipped}
    assert {
        "flowdet_plugin/detectors/weights/tiny.safetensors",
        "scenarios/suites/euro_ncap_aeb.yaml",
        "scenarios/catalogue/stop_and_go.yaml",
    } <= names
    assert sum(p.stat().st_size for p in shipped) < 64 * 2**20  # Ray refuses packages of 512 MiB, warns at 256


def _cases(out: Path) -> list[dict]:
    cases = json.loads((out / "suite.json").read_text())["cases"]
    return [{k: v for k, v in c.items() if k != "time_s"} for c in cases]


def _records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}


def test_a_suite_on_a_two_node_cluster_ships_the_package_and_matches_the_local_run(tmp_path, cluster, monkeypatch):
    monkeypatch.chdir(tmp_path)  # Ray puts the driver's folder on the workers' path: not the checkout
    selection = {"cases": CASES, "perceptions": ["none"]}
    run_suite("euro_ncap_aeb", tmp_path / "local", backend="local", workers=1, **selection)

    inits = []
    real_init = ray.init
    monkeypatch.setattr(ray, "init", lambda **kw: inits.append(copy.deepcopy(kw)) or real_init(**kw))  # Ray edits it
    ray_run = run_suite(
        "euro_ncap_aeb", tmp_path / "ray", backend="ray", workers=2, address=cluster.address, **selection
    )
    assert len(inits) == 1 and inits[0]["address"] == cluster.address
    assert inits[0]["runtime_env"] == cluster_runtime_env(worker_threads(2))  # the package travels with the job

    assert ray_run["counts"] == {**ray_run["counts"], "runs": 2, "ok": 2, "error": 0}
    local, remote = _records(tmp_path / "local"), _records(tmp_path / "ray")
    assert set(local) == set(remote) and len(remote) == 2
    assert all(r["status"] == "ok" for r in remote.values())
    assert all(local[k]["result"] == remote[k]["result"] for k in local)  # determinism across backends
    assert _cases(tmp_path / "local") == _cases(tmp_path / "ray")
    assert {r["node"] for r in remote.values()} == {n.node_id for n in cluster.list_all_nodes()}

    # A task under that runtime_env imports flowdet from the uploaded copy, not from this checkout.
    ray.init(address=cluster.address, runtime_env=cluster_runtime_env(1), log_to_driver=False)

    @ray.remote(num_cpus=1)
    def where() -> dict[str, str]:
        import importlib

        return {name: importlib.import_module(name).__file__ for name in PACKAGES}

    found = ray.get(where.remote())
    assert all(not Path(f).is_relative_to(ROOT) and "py_modules_files" in f for f in found.values()), found
    weights = Path(found["flowdet_plugin"]).parent / "detectors" / "weights" / "tiny.safetensors"
    assert weights.is_file()  # the node sees the uploaded package data (its node is this machine)
