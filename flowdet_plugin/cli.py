"""`flowdet` command line: one short function per command over the library modules.

Commands: ``scenarios`` (the catalogue and suites), ``render`` (a labelled clip), ``dataset`` (COCO +
YOLO data), ``train-detector``, ``eval-detector``, ``export-onnx``, ``run`` (the main job), ``compare``
(every policy on the same frames), ``train-policy`` (the REINFORCE baseline), ``sweep``,
``test-scenarios`` (closed-loop criteria and protocol suites, JUnit), ``experiment`` (the paper's
tables and the project's studies) and ``report`` (a result folder's page).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from pathlib import Path
from typing import get_args

from pydantic import ValidationError

from flowdet_plugin.common.camera_size import parse_camera_size
from flowdet_plugin.common.sigterm import Terminated, sigterm_as_interrupt
from flowdet_plugin.export.clip_writer import ClipWriter, write_frames
from flowdet_plugin.export.staging import (
    OutputDirError,
    check_output_dir,
    contents,
    folder_name,
    refuse_reading_from,
    staged_output_dir,
    staged_output_files,
)
from flowdet_plugin.forecast.consumer import FORECASTERS
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.suite import is_suite, load_suite, suite_names
from flowdet_plugin.runs.config import CompareConfig, RunConfig
from flowdet_plugin.selection.action_sets import ACTION_SETS, DEFAULT_ACTION_SET
from flowdet_plugin.selection.config import DEFAULT_POLICY, DEFAULT_RUN_V, FUNCTION_V, TIMELY_V
from flowdet_plugin.selection.latency import LatencySource
from flowdet_plugin.selection.operating_point import Platform
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SCHEDULERS
from flowdet_plugin.sources.clip import SimulatedClip
from renderers import RENDERERS, RendererUnavailable
from scenarios.catalogue import ScenarioError, catalogue_names, load_scenario
from scenarios.compute import COMPUTE_PROFILES

PLATFORM_CHOICES = get_args(Platform)
OVERWRITE_HELP = "replace an earlier flowdet output in --out"
BACKEND_HELP = "local: a process pool on this machine; ray: a Ray cluster (pip install '.[ray]'; --address)"
FILE_OVERWRITE_HELP = "replace an earlier file of flowdet's at --out (one whose metadata says flowdet wrote it)"
DEFAULT_POLICY_OUT = "runs/reinforce.safetensors"
ACTION_SET_NAMES = tuple(ACTION_SETS)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for name in catalogue_names():
        spec = load_scenario(name)
        c = spec.camera
        print(
            f"{name:16s} {spec.env_id:14s} {spec.duration:5.0f} s  {c.width}x{c.height}@{c.fps:g}fps  "
            f"{spec.description.strip()}"
        )
    print("\nsuites (flowdet test-scenarios SUITE):")
    for name in suite_names():
        suite = load_suite(name)
        families = ", ".join(f.name for f in suite.families)
        print(f"{name:16s} {len(expand(suite)):3d} cases  {families}  ({suite.protocol})")
    return 0


def _one_process_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--one-process",
        dest="render_process",
        action="store_false",
        default=None,
        help="simulate and render in this process (default: a second process renders ahead; the outputs are the same)",
    )


def _cmd_render(args: argparse.Namespace) -> int:
    spec = load_scenario(args.scenario)
    out = Path(args.out or f"runs/{folder_name(spec.name)}")
    clip = SimulatedClip(
        spec,
        seed=args.seed,
        frames=args.frames,
        renderer=args.renderer,
        with_flow=args.flow,
        render_process=args.render_process is not False,
    )
    with staged_output_dir(out, overwrite=args.overwrite, command="render") as stage:
        writer = ClipWriter(
            stage, spec.camera.fps, f"flowdet {spec.name} seed {clip.seed}", flow=args.flow, depth=args.depth
        )
        n = write_frames(writer, clip, total=clip.rendered_count, label=f"render {spec.name}")
        (stage / "scenario.json").write_text(
            json.dumps({"seed": clip.seed, "renderer": args.renderer, "spec": spec.model_dump(mode="json")}, indent=2)
        )
    print(f"wrote {n} frames to {out}/ ({contents(out)})")
    return 0


def _parse_seeds(text: str) -> list[int]:
    """'10000:10003' -> [10000, 10001, 10002]; '10000,10007' -> [10000, 10007]."""
    try:
        if ":" in text:
            lo, hi = (int(p) for p in text.split(":"))
            return list(range(lo, hi))
        return [int(p) for p in text.split(",") if p]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'A:B' or 'A,B,...' integers, got {text!r}") from None


def _cmd_dataset(args: argparse.Namespace) -> int:
    from flowdet_plugin.training.config import DatasetConfig
    from flowdet_plugin.training.dataset import write_dataset

    cfg = DatasetConfig(**_given_fields(args, DatasetConfig))
    specs = [load_scenario(name) for name in (cfg.scenarios or catalogue_names())]
    with staged_output_dir(Path(args.out), overwrite=args.overwrite, command="dataset") as stage:
        merged = write_dataset(cfg, stage, specs=specs)
    counts = f"{len(merged['images'])} images, {len(merged['annotations'])} boxes"
    print(f"wrote {counts} to {args.out}/ ({contents(args.out)})")
    return 0


def _cmd_train_detector(args: argparse.Namespace) -> int:
    from flowdet_plugin.training.config import TrainConfig
    from flowdet_plugin.training.train import train_detector

    given = _given_fields(args, TrainConfig)
    if given.get("scenarios") == []:  # `--scenarios` with no names: the default, the whole catalogue
        del given["scenarios"]
    weights = train_detector(
        TrainConfig(**given),
        Path(args.out),
        Path(args.cache),
        command="flowdet " + " ".join(sys.argv[1:]),
        device=args.device,
        workers=args.workers,
    )
    print(f"wrote {weights} and {Path(args.out) / 'training.json'}")
    return 0


def _cmd_eval_detector(args: argparse.Namespace) -> int:
    from flowdet_plugin.detectors.registry import open_detector
    from flowdet_plugin.training.config import EvalConfig
    from flowdet_plugin.training.detection_range import detection_ranges, range_summary
    from flowdet_plugin.training.evaluate import metrics_table, run_detectors, score, write_evaluation

    cfg = EvalConfig(**_given_fields(args, EvalConfig))
    out = Path(args.out)
    check_output_dir(out, args.overwrite)
    model = open_detector(cfg.model, cfg.device)
    sizes = [parse_camera_size(size) for size in cfg.input_sizes] if cfg.input_sizes else [None]
    detectors = [model.at_input_size(size) for size in sizes]
    specs = [load_scenario(name) for name in cfg.scenarios]
    clips = [(spec, seed) for spec in specs for seed in (cfg.seeds or [spec.seed])]
    records = run_detectors(detectors, clips, cfg.frames)
    curves = detection_ranges(detectors, seeds=tuple(cfg.range_seeds), c_th=cfg.c_th) if cfg.range_seeds else []
    with staged_output_dir(out, args.overwrite, "eval-detector") as stage:
        for i, (detector, record) in enumerate(zip(detectors, records)):
            metrics = score(record, cfg.c_th)
            metrics["model"] = detector.name
            metrics["clips"] = [{"scenario": spec.name, "seed": seed} for spec, seed in clips]
            folder = stage if len(detectors) == 1 else stage / folder_name(detector.name)
            write_evaluation(record, metrics, folder)
            print(f"{detector.name}:\n{metrics_table(metrics)}")
            if curves:
                (folder / "range.json").write_text(curves[i].model_dump_json(indent=2))
                print(range_summary(curves[i]))
    where = f"{out}/" if len(detectors) == 1 else f"{out}/<model@size>/ for each size:"
    extra = ", range.json" if curves else ""
    print(f"wrote {where} metrics.json, detections.coco.json, annotations.coco.json{extra}")
    return 0


def _cmd_export_onnx(args: argparse.Namespace) -> int:
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.detectors.onnx_adapter import declaration_path, export_onnx, is_flowdet_export

    out = Path(args.out)
    detector = load_detector(args.model, "cpu")
    files = [out, declaration_path(out)]
    with staged_output_files(
        files, args.overwrite, written_by_flowdet=is_flowdet_export, command="export-onnx"
    ) as stage:
        export_onnx(detector, stage / out.name)
    print(f"wrote {out} and {files[1]}")
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    from flowdet_plugin.experiments.registry import ExperimentOptions, planned, run_planned
    from flowdet_plugin.report import report_beside

    given = _given_fields(args, ExperimentOptions)
    if args.clip:
        given["clip"] = [_clip_ref(text) for text in args.clip]
    plan = planned(args.name, ExperimentOptions(**given))  # bad names and options fail before --out is looked at
    out = Path(args.out)
    with staged_output_dir(out, args.overwrite, "experiment") as stage:
        paths = run_planned(plan, stage)
        paths += filter(None, [report_beside(stage)])
    for path in paths:
        print(f"wrote {out / path.name}")
    return 0


def _given_fields(args: argparse.Namespace, model) -> dict:
    """The command-line values a user gave for ``model``'s fields (the rest keep their defaults)."""
    return {k: v for k, v in vars(args).items() if k in model.model_fields and v is not None}


def _clip_ref(text: str):
    """``SCENARIO:SEED`` -> a ClipRef (a clear error naming the option otherwise)."""
    from flowdet_plugin.experiments.config import ClipRef

    scenario, sep, seed = text.rpartition(":")
    if not sep or not scenario or not seed.isdigit():
        raise ValueError(f"--clip: expected SCENARIO:SEED (e.g. stop_and_go:3), got {text!r}")
    return ClipRef(scenario=scenario, seed=int(seed))


def _cmd_run(args: argparse.Namespace) -> int:
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.runs.run import run_scenario, summary_lines

    cfg = RunConfig(**_given_fields(args, RunConfig))
    inputs = cfg.inputs()
    name = inputs[0].stem if inputs else cfg.scenario_spec().name
    out = Path(args.out or f"runs/run_{folder_name(name)}_{folder_name(cfg.policy)}")
    summary = run_scenario(cfg, out, overwrite=args.overwrite)
    print("\n".join(summary_lines(summary)))
    print(f"wrote {out}/ ({contents(out)})")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import report_beside
    from flowdet_plugin.runs.compare import write_comparison

    cfg = CompareConfig(**_given_fields(args, CompareConfig))
    out = Path(args.out)
    refuse_reading_from(out, cfg.inputs())
    with staged_output_dir(out, args.overwrite, "compare") as stage:
        paths = [*write_comparison(cfg, stage), *filter(None, [report_beside(stage)])]
        table = (stage / "compare.md").read_text()
    for path in paths:
        print(f"wrote {out / path.name}")
    print(table)
    return 0


def _cmd_train_policy(args: argparse.Namespace) -> int:
    from flowdet_plugin.perception.recording import record_outcomes
    from flowdet_plugin.selection.operating_point import announce, operating_setup
    from flowdet_plugin.selection.reinforce import is_policy_file, save_policy
    from flowdet_plugin.sources.clip import SimulatedClip
    from flowdet_plugin.training.reinforce import train_policy
    from flowdet_plugin.training.reinforce_config import PolicyTrainingConfig

    cfg = PolicyTrainingConfig(**_given_fields(args, PolicyTrainingConfig))
    spec = load_scenario(cfg.scenario)
    setup = operating_setup(spec.camera.fps, V=cfg.V, platform_scale=cfg.platform_scale)
    config, profile, point = setup.selection, setup.profile, setup.point
    out = Path(args.out)
    with staged_output_files([out], args.overwrite, written_by_flowdet=is_policy_file, command="train-policy") as stage:
        announce(point)
        recorded = []
        for seed in cfg.seeds:
            clip = SimulatedClip(spec, seed=seed, frames=cfg.frames)
            recorded += record_outcomes(clip, config, total=clip.rendered_count)
        net, returns = train_policy(recorded, config, profile, episodes=cfg.episodes, seed=cfg.seed)
        record = {
            "scenario": spec.name,
            "seeds": cfg.seeds,
            "frames": len(recorded),
            "episodes": cfg.episodes,
            "V": cfg.V,
            "platform_scale": point.platform_scale,
            "first_return": returns[0],
            "last_return": returns[-1],
        }
        save_policy(net, stage / out.name, record)
    print(f"returns: first {returns[0]:.0f}, best {max(returns):.0f}, last {returns[-1]:.0f}; wrote {args.out}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import report_beside
    from flowdet_plugin.sweep.runner import run_sweep
    from flowdet_plugin.sweep.spec import load_sweep_spec

    data = run_sweep(
        load_sweep_spec(args.spec),
        Path(args.out),
        args.backend,
        workers=args.workers,
        address=args.address,
        command="sweep",
    )
    page = report_beside(Path(args.out))
    c = data["counts"]
    print(f"{c['runs']} runs: {c['skipped']} already done, {c['ok']} ok, {c['error']} failed ({c['wall_s']} s)")
    print((Path(args.out) / "aggregate.md").read_text())
    print(f"wrote {args.out}/ ({contents(Path(args.out))})")
    if not page:
        print("report.html not written (see the warning above)")
    return 1 if c["error"] else 0


def _cmd_test_scenarios(args: argparse.Namespace) -> int:
    from flowdet_plugin.closedloop.cases import case_line, case_outcome, scenario_cases
    from flowdet_plugin.closedloop.criteria import short_run_warning
    from flowdet_plugin.closedloop.junit import JUNIT, write_junit
    from flowdet_plugin.report import REPORT, report_beside
    from flowdet_plugin.sweep.runner import run_sweep
    from flowdet_plugin.sweep.spec import SweepSpec

    suites = [name for name in args.scenarios if is_suite(name)]
    if suites:
        if len(args.scenarios) > 1:
            raise ValueError(
                f"test-scenarios: run one suite at a time, without scenarios beside it (got {args.scenarios})"
            )
        return _test_suite(args)
    if args.cases or args.perception:
        raise ValueError("--cases and --perception apply to a suite (flowdet scenarios lists them)")
    names = args.scenarios or [n for n in catalogue_names() if load_scenario(n).criteria is not None]
    spec = SweepSpec(
        name="test-scenarios",
        kind="closed_loop",
        scenarios=names,
        seeds=args.seed,  # None: each scenario's own
        policies=args.policy or [DEFAULT_POLICY],
        frames=args.frames,
        fps=args.fps,
        schedulers=args.scheduler or [DEFAULT_SCHEDULER],
        compute=[args.compute],
        platform=args.platform,
        actions=args.actions,
    )
    for name in names:
        if warning := short_run_warning(load_scenario(name), frames=args.frames, fps=args.fps):
            print(f"flowdet: warning: {warning}", file=sys.stderr)
    out = Path(args.out)
    data = run_sweep(
        spec,
        out,
        args.backend,
        workers=args.workers,
        address=args.address,
        command="test-scenarios",
        stale=(JUNIT, REPORT),
    )
    cases = scenario_cases(out, data["keys"])
    write_junit(out / JUNIT, cases)
    page = report_beside(out)
    for c in cases:
        print(f"{c['scenario']:12s} {c['name']:28s} {case_line(c)}")
    outcomes = [case_outcome(c) for c in cases]
    skipped = f", {outcomes.count('skipped')} skipped (not measured)" if "skipped" in outcomes else ""
    written = [out / JUNIT, out / "aggregate.md", *([page] if page else [])]
    print(f"{outcomes.count('passed')}/{len(cases)} passed{skipped}; wrote {', '.join(map(str, written))}")
    return 1 if {"failed", "error"} & set(outcomes) else 0


def _test_suite(args: argparse.Namespace) -> int:
    from flowdet_plugin.protocols.results import JUNIT, SUITE_JSON, SUITE_MD
    from flowdet_plugin.protocols.run import run_suite
    from flowdet_plugin.protocols.summary import totals_table
    from flowdet_plugin.report import report_beside

    if args.frames is not None:
        raise ValueError(
            "--frames: a suite's cases end when their outcome is decided (or at the suite's max_duration_s)"
        )
    if args.policy:
        raise ValueError(
            f"--policy: a suite runs policies as perception conditions: --perception {' '.join(args.policy)}"
        )
    if args.scheduler and len(args.scheduler) > 1:
        raise ValueError("--scheduler: a suite runs one scheduler; run each into its own --out")
    out = Path(args.out)
    data = run_suite(
        args.scenarios[0],
        out,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        cases=args.cases,
        perceptions=args.perception,
        seeds=args.seed,
        actions=args.actions,
        scheduler=(args.scheduler or [DEFAULT_SCHEDULER])[0],
        platform=args.platform,
        fps=args.fps,
        compute=args.compute,
    )
    page = report_beside(out)
    c = data["counts"]
    print(f"{c['runs']} runs: {c['skipped']} already done, {c['ok']} ok, {c['error']} failed ({c['wall_s']} s)")
    print(totals_table(data))
    written = [out / JUNIT, out / SUITE_JSON, out / SUITE_MD, *([page] if page else [])]
    print(f"wrote {', '.join(map(str, written))}")
    return 1 if any(not case["passed"] for case in data["cases"]) else 0


def _cmd_report(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import rebuild_reports

    for path in rebuild_reports(Path(args.folder)):
        print(f"wrote {path}")
    return 0


DESCRIPTION = """flowdet: real-time detection (ODN or ODN + optical flow) chosen per frame by Lyapunov
drift-plus-penalty, on highway-env scenarios rendered by pybullet, scored against exact ground truth."""

EXAMPLES = """examples:
  flowdet run stop_and_go                      the main job -> runs/run_stop_and_go_lyapunov/report.html
  flowdet test-scenarios lead_brake --seed 1   a closed-loop scenario test -> runs/scenario_tests/junit.xml
  flowdet render my_scenario.yaml --flow       your own scenario's clip with ground truth -> runs/my_scenario/

`flowdet COMMAND --help` describes a command's options; docs/usage.md the outputs."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with each option's default appended where the text does not state one already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
            or isinstance(action, argparse._HelpAction)
        ):
            return text
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else default
        return f"{text} (default {shown})"


def _described(field: str, model=RunConfig, *, as_range: bool = False) -> str:
    """The help text of a config field (``RunConfig``'s unless ``model`` names another pydantic model): its
    description (one source for the config and the CLI), with the field's default where the description does
    not state one; ``as_range``: a default of consecutive integers shown as the option takes it, 'A:B'."""
    info = model.model_fields[field]
    if info.is_required():
        return info.description
    default = info.get_default(call_default_factory=True)
    shown = (
        default is not None and not isinstance(default, bool) and default != () and "default" not in info.description
    )
    return info.description + (f" (default {_shown(default, as_range=as_range)})" if shown else "")


def _shown(value, *, as_range: bool) -> str:
    """A default as the command line takes it: a list space-separated (``as_range``: consecutive integers 'A:B')."""
    if isinstance(value, (list, tuple)):
        if as_range and len(value) > 1 and list(value) == list(range(value[0], value[0] + len(value))):
            return f"{value[0]}:{value[-1] + 1}"
        return " ".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def _run_options() -> argparse.ArgumentParser:
    """The options ``run`` and ``compare`` share (a parent parser), each described by its config field."""
    shared = argparse.ArgumentParser(add_help=False, formatter_class=HelpFormatter)
    shared.add_argument("scenario", nargs="?", help=_described("scenario"))
    shared.add_argument("--seed", type=int, help=_described("seed"))
    shared.add_argument("--frames", type=int, help=_described("frames"))
    shared.add_argument("--size", help=_described("size"))
    shared.add_argument("--actions", choices=ACTION_SET_NAMES, help=_described("actions"))
    shared.add_argument("--scheduler", choices=SCHEDULERS, help=_described("scheduler"))
    shared.add_argument("--compute", choices=COMPUTE_PROFILES, help=_described("compute"))
    shared.add_argument("--forecast", choices=FORECASTERS, help=_described("forecast"))
    shared.add_argument("--platform", choices=PLATFORM_CHOICES, help=_described("platform"))
    shared.add_argument("--platform-scale", type=float, help=_described("platform_scale"))
    _one_process_flag(shared)
    shared.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    return shared


def _add_render(sub) -> None:
    """``flowdet render`` and its options."""
    render = sub.add_parser("render", help="render a labelled clip of a scenario")
    render.add_argument("scenario", help="catalogue name or path of a scenario YAML file")
    render.add_argument("--frames", type=int, help="number of frames (default: the scenario's duration)")
    render.add_argument("--seed", type=int, help="seed (default: the scenario's)")
    render.add_argument("--out", help="output directory (default: runs/SCENARIO)")
    _one_process_flag(render)
    render.add_argument("--flow", action="store_true", help="also write ground-truth forward flow (flow/NNNNNN.npy)")
    render.add_argument("--depth", action="store_true", help="also write depth in metres (depth/NNNNNN.npy)")
    render.add_argument(
        "--renderer", default="tiny", choices=sorted(RENDERERS), help="tiny (CPU, default) or egl (GPU)"
    )
    render.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    render.set_defaults(func=_cmd_render)


def _add_dataset(sub) -> None:
    """``flowdet dataset`` and its options (help texts: ``DatasetConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import DatasetConfig

    def described(field: str) -> str:
        return _described(field, DatasetConfig)

    dataset = sub.add_parser("dataset", help="export COCO + YOLO training/evaluation data across the catalogue")
    dataset.add_argument("--out", required=True, help="output directory (COCO json + YOLO labels + images)")
    dataset.add_argument("--scenarios", nargs="*", help=described("scenarios"))
    dataset.add_argument(
        "--seeds", type=_parse_seeds, help=_described("seeds", DatasetConfig, as_range=True) + "; 'A:B' or 'A,B'"
    )
    dataset.add_argument("--split", choices=["train", "eval"], help=described("split"))
    dataset.add_argument("--frames", type=int, help=described("frames"))
    dataset.add_argument("--renderer", choices=sorted(RENDERERS), help=described("renderer"))
    dataset.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    dataset.set_defaults(func=_cmd_dataset)


def _add_train_detector(sub) -> None:
    """``flowdet train-detector`` and its options (help texts: ``TrainConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import TrainConfig

    def described(field: str) -> str:
        return _described(field, TrainConfig)

    train = sub.add_parser("train-detector", help="train a detector on simulator renders (seeds >= 10000)")
    train.add_argument(
        "--model", choices=["tiny", "complex"], required=True, help=TrainConfig.model_fields["model"].description
    )
    train.add_argument(
        "--out",
        required=True,
        help="run directory (checkpoint.pt, <model>.safetensors, training.json); rerun to resume",
    )
    train.add_argument("--epochs", type=int, help=described("epochs"))
    train.add_argument("--batch-size", type=int, help=described("batch_size"))
    train.add_argument("--lr", type=float, help=described("lr"))
    train.add_argument(
        "--seeds", type=_parse_seeds, help=_described("seeds", TrainConfig, as_range=True) + "; 'A:B' or 'A,B'"
    )
    train.add_argument("--scenarios", nargs="*", help=described("scenarios"))
    train.add_argument(
        "--approach-seeds", type=_parse_seeds, help=_described("approach_seeds", TrainConfig, as_range=True)
    )
    train.add_argument("--init", help=described("init"))
    train.add_argument("--clip-frames", type=int, help=described("clip_frames"))
    train.add_argument("--frame-step", type=int, help=described("frame_step"))
    train.add_argument("--max-images", type=int, help=described("max_images"))
    train.add_argument("--train-seed", dest="seed", type=int, help=described("seed"))
    train.add_argument("--cache", default="runs/cache/detector_data", help="rendered-data cache directory")
    train.add_argument("--workers", type=int, default=0, help="render processes (default: one per core)")
    train.add_argument("--device", help="cpu or cuda (default: cuda when present)")
    train.set_defaults(func=_cmd_train_detector)


def _add_eval_detector(sub) -> None:
    """``flowdet eval-detector`` and its options (help texts: ``EvalConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import EvalConfig

    def described(field: str) -> str:
        return _described(field, EvalConfig)

    evaluate = sub.add_parser("eval-detector", help="score a detector on held-out seeds (< 10000)")
    evaluate.add_argument("--model", help=described("model"))
    evaluate.add_argument("--scenario", dest="scenarios", metavar="SCENARIO", nargs="+", help=described("scenarios"))
    evaluate.add_argument(
        "--seed", dest="seeds", metavar="SEED", type=int, action="append", help=described("seeds") + "; repeatable"
    )
    evaluate.add_argument("--frames", type=int, help=described("frames"))
    evaluate.add_argument("--c-th", type=float, help=described("c_th"))
    evaluate.add_argument("--input-size", dest="input_sizes", metavar="WxH", nargs="+", help=described("input_sizes"))
    evaluate.add_argument(
        "--range-seeds", type=_parse_seeds, help=_described("range_seeds", EvalConfig) + "; 'A:B' or 'A,B'"
    )
    evaluate.add_argument("--device", help=described("device"))
    evaluate.add_argument("--out", required=True, help="output directory (eval.json, eval.md; one folder per size)")
    evaluate.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    evaluate.set_defaults(func=_cmd_eval_detector)


def _add_export_onnx(sub) -> None:
    """``flowdet export-onnx`` and its options."""
    export = sub.add_parser("export-onnx", help="export a detector to ONNX with its layout declaration")
    export.add_argument("--model", default="tiny", help="tiny, complex or a .safetensors file")
    export.add_argument(
        "--out",
        required=True,
        help="path of the .onnx file (its layout declaration goes beside it: NAME.layout.json); an existing file "
        "needs --overwrite",
    )
    export.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a model flowdet exported (its ONNX metadata holds written_by=flowdet) and its layout file",
    )
    export.set_defaults(func=_cmd_export_onnx)


def _add_run(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet run`` and its options."""
    run = sub.add_parser(
        "run",
        parents=[shared],
        help="the main job: ODN / Hybrid chosen per frame by drift-plus-penalty on a scenario",
    )
    run.add_argument(
        "--policy",
        help="lyapunov (default; the paper's utility), lyapunov_timely (a utility that knows time), "
        "lyapunov_function (and what the driving function needs: range or freshness), literal, reinforce (paper set "
        "only) or an action of the set alone",
    )
    run.add_argument("--latency", choices=get_args(LatencySource), help=_described("latency"))
    run.add_argument(
        "--V",
        type=float,
        help=f"Lyapunov trade-off V (default {TIMELY_V:g} for lyapunov_timely, {FUNCTION_V:g} for lyapunov_function, "
        f"{DEFAULT_RUN_V:g} for the others; the paper's is 90)",
    )
    run.add_argument(
        "--fps", type=float, help=_described("fps") + "; with --video / --images: their frame rate where none is stored"
    )
    source = run.add_mutually_exclusive_group()
    source.add_argument("--clip", metavar="DIR", help=_described("clip"))
    source.add_argument("--video", dest="video_file", metavar="FILE", help=_described("video_file"))
    source.add_argument("--images", metavar="DIR", help=_described("images"))
    run.add_argument("--no-video", dest="video", action="store_false", default=None, help="skip annotated.mp4")
    run.add_argument("--out", help="output directory (default runs/run_SCENARIO_POLICY)")
    run.set_defaults(func=_cmd_run)


def _add_compare(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet compare`` and its options."""
    compare = sub.add_parser(
        "compare", parents=[shared], help="every policy on the same rendered frames (the paper's Fig. 4)"
    )
    compare.add_argument("--policies", nargs="+", help=CompareConfig.model_fields["policies"].description)
    compare.add_argument("--V", type=float, help="V of every rule (default: each rule's own, as in run)")
    compare.add_argument("--fps", type=float, help=_described("fps"))
    compare.add_argument("--clip", metavar="DIR", help=_described("clip"))
    compare.add_argument("--out", required=True, help="output directory (compare.json, compare.md, report.html)")
    compare.set_defaults(func=_cmd_compare)


def _add_train_policy(sub) -> None:
    """``flowdet train-policy`` and its options (help texts: ``PolicyTrainingConfig``'s field descriptions)."""
    from flowdet_plugin.training.reinforce_config import PolicyTrainingConfig

    def described(field: str) -> str:
        return _described(field, PolicyTrainingConfig)

    policy = sub.add_parser(
        "train-policy", help="train the REINFORCE baseline (Comp3) on recorded traces of training seeds"
    )
    policy.add_argument("--scenario", help=described("scenario"))
    policy.add_argument(
        "--seed",
        dest="seeds",
        metavar="SEED",
        type=int,
        action="append",
        required=True,
        help=described("seeds") + "; repeatable",
    )
    policy.add_argument("--frames", type=int, help=described("frames"))
    policy.add_argument("--episodes", type=int, help=described("episodes"))
    policy.add_argument("--platform-scale", type=float, help=described("platform_scale"))
    policy.add_argument("--V", type=float, help=described("V"))
    policy.add_argument("--train-seed", dest="seed", metavar="SEED", type=int, help=described("seed"))
    policy.add_argument(
        "--out",
        default=DEFAULT_POLICY_OUT,
        help=f"policy file (default {DEFAULT_POLICY_OUT}; `--policy reinforce` uses the shipped "
        "flowdet_plugin/selection/weights/reinforce.safetensors, replaced only when named here with --overwrite)",
    )
    policy.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a policy file flowdet wrote (its safetensors metadata holds flowdet=reinforce-policy)",
    )
    policy.set_defaults(func=_cmd_train_policy)


def _sweep_options() -> argparse.ArgumentParser:
    """The options ``sweep`` and ``test-scenarios`` share (a parent parser): where the runs go."""
    shared = argparse.ArgumentParser(add_help=False, formatter_class=HelpFormatter)
    shared.add_argument("--backend", choices=["local", "ray"], default="local", help=BACKEND_HELP)
    shared.add_argument("--workers", type=int, default=2, help="parallel runs")
    shared.add_argument("--address", help="Ray cluster address (with --backend ray; default: start a local Ray)")
    return shared


def _add_sweep(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet sweep`` and its options."""
    sweep = sub.add_parser(
        "sweep",
        parents=[shared],
        help="run a sweep YAML (scenarios x seeds x policies x V ...), resumable, locally or on Ray",
    )
    sweep.add_argument("spec", help="sweep YAML (see examples/sweep_small.yaml)")
    sweep.add_argument("--out", required=True, help="results directory; rerun with the same to resume")
    sweep.set_defaults(func=_cmd_sweep)


def _add_test_scenarios(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet test-scenarios`` and its options (help texts: ``SweepSpec``'s and ``RunConfig``'s fields)."""
    from flowdet_plugin.sweep.spec import SweepSpec

    def described(field: str) -> str:
        return _described(field, SweepSpec)

    tests = sub.add_parser(
        "test-scenarios", parents=[shared], help="closed-loop scenario tests against their criteria; JUnit XML"
    )
    tests.add_argument(
        "scenarios",
        nargs="*",
        help="scenario names or YAML paths (default: every catalogue scenario with criteria), or one suite "
        "(euro_ncap_aeb, euro_ncap_acc, un_r152 or a suite YAML: see flowdet scenarios)",
    )
    tests.add_argument(
        "--cases", nargs="+", action="extend", metavar="GLOB", help="a suite's cases, e.g. 'CCRs_*_o100'"
    )
    tests.add_argument(
        "--perception",
        nargs="+",
        action="extend",
        metavar="NAME",
        help="a suite's perception conditions: ground_truth, ground_truth_delayed[:POLICY], none or a policy "
        "(default: the default policy)",
    )
    tests.add_argument("--seed", type=int, action="append", help=described("seeds") + "; repeatable")
    tests.add_argument("--policy", action="append", help=described("policies") + "; repeatable")
    tests.add_argument("--actions", choices=ACTION_SET_NAMES, default=DEFAULT_ACTION_SET, help=_described("actions"))
    tests.add_argument("--frames", type=int, help=described("frames"))
    tests.add_argument("--fps", type=float, help=_described("fps"))
    tests.add_argument(
        "--scheduler", action="append", choices=SCHEDULERS, help=_described("scheduler") + "; repeatable"
    )
    tests.add_argument("--compute", choices=COMPUTE_PROFILES, help=_described("compute"))
    tests.add_argument("--platform", choices=PLATFORM_CHOICES, default="measured-here", help=_described("platform"))
    tests.add_argument("--out", default="runs/scenario_tests", help="junit.xml, aggregate.md and one folder per run")
    tests.set_defaults(func=_cmd_test_scenarios)


def _add_experiment(sub) -> None:
    """``flowdet experiment`` and its options."""
    experiment = sub.add_parser("experiment", help="the paper's tables and figure from ground truth (held-out seeds)")
    experiment.add_argument(
        "name",
        nargs="+",
        help="table3 (mAP50), table4 (latency), table5 (counts), fig3 (CDFs), vsweep (utility vs backlog over V), all "
        "(those five), stress (traffic density), soak (20,000 frames), streaming (both schedulers x fps, sAP and the "
        "timely ceiling), forecast (each action's results forecast by flow or a tracker), switching (the action sets x "
        "both utilities x forecasters against the best fixed action and the ceiling)",
    )
    experiment.add_argument("--out", required=True, help="directory for NAME.json, NAME.md and NAME_*.png")
    experiment.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    from flowdet_plugin.experiments.registry import ExperimentOptions

    def described(field: str) -> str:
        return ExperimentOptions.model_fields[field].description

    experiment.add_argument("--scenario", default="stop_and_go", help=described("scenario"))
    experiment.add_argument("--seed", type=int, action="append", help=described("seed"))
    experiment.add_argument("--frames", type=int, help=described("frames"))
    experiment.add_argument("--timing-frames", type=int, help=described("timing_frames"))
    experiment.add_argument("--models", nargs="+", help=described("models"))
    experiment.add_argument("--estimators", nargs="+", help=described("estimators"))
    experiment.add_argument("--variants", nargs="+", help=described("variants"))
    experiment.add_argument("--c-th", type=float, default=0.5, help=described("c_th"))
    experiment.add_argument("--levels", type=int, nargs="+", help=described("levels"))
    experiment.add_argument("--soak-frames", type=int, help=described("soak_frames"))
    experiment.add_argument("--fps", type=float, nargs="+", help=described("fps"))
    experiment.add_argument("--platform", choices=PLATFORM_CHOICES, help=described("platform"))
    experiment.add_argument("--workers", type=int, help=described("workers"))
    experiment.add_argument("--clip", action="append", metavar="SCENARIO:SEED", help=described("clip"))
    experiment.add_argument("--compute", action="append", choices=COMPUTE_PROFILES, help=described("compute"))
    experiment.add_argument("--scheduler", action="append", choices=SCHEDULERS, help=described("scheduler"))
    experiment.add_argument("--sets", nargs="+", choices=list(ACTION_SETS), help=described("sets"))
    experiment.set_defaults(func=_cmd_experiment)


def _add_report(sub) -> None:
    """``flowdet report`` and its options."""
    report = sub.add_parser(
        "report", help="(re)build report.html of a run, compare, test-scenarios, sweep or experiment folder"
    )
    report.add_argument(
        "folder", metavar="DIR", help="a folder that one of those commands wrote (a sweep's run pages are rebuilt too)"
    )
    report.set_defaults(func=_cmd_report)


def build_parser() -> argparse.ArgumentParser:
    """The `flowdet` command line: one short function per command adds its parser."""
    parser = argparse.ArgumentParser(
        prog="flowdet", description=DESCRIPTION, epilog=EXAMPLES, formatter_class=HelpFormatter
    )
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="COMMAND",
        parser_class=functools.partial(argparse.ArgumentParser, formatter_class=HelpFormatter),
    )
    sub.add_parser("scenarios", help="list the scenario catalogue").set_defaults(func=_cmd_scenarios)
    _add_render(sub)
    _add_dataset(sub)
    _add_train_detector(sub)
    _add_eval_detector(sub)
    _add_export_onnx(sub)
    shared = _run_options()
    _add_run(sub, shared)
    _add_compare(sub, shared)
    _add_train_policy(sub)
    runs = _sweep_options()
    _add_sweep(sub, runs)
    _add_test_scenarios(sub, runs)
    _add_experiment(sub)
    _add_report(sub)
    return parser


def _flags(parser: argparse.ArgumentParser, command: str) -> dict[str, str]:
    """A command's option destinations -> the option a user types (``seeds`` -> ``--seed``)."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return {a.dest: a.option_strings[0] for a in sub._actions if a.option_strings}


def _where(loc: tuple, flags: dict[str, str]) -> str:
    """Where a config error lies, as the command line names it: the option for a field it sets (a list's
    index left out), else the field path."""
    if loc and loc[0] in flags and all(isinstance(p, int) for p in loc[1:]):
        return flags[loc[0]]
    return ".".join(str(p) for p in loc)


def main(argv: list[str] | None = None) -> int:
    """The command line; SIGTERM ends a command as Ctrl-C does (status 143)."""
    with sigterm_as_interrupt():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "frames", None) is not None and args.frames <= 0:
        print(f"flowdet: error: --frames must be positive, got {args.frames}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ValidationError as exc:
        flags = _flags(parser, args.command)
        for err in exc.errors():
            where = _where(err["loc"], flags)
            print(
                f"flowdet: error: {where + ': ' if where else ''}{err['msg'].removeprefix('Value error, ')}",
                file=sys.stderr,
            )
        return 2
    except (ScenarioError, OutputDirError, RendererUnavailable, ValueError, RuntimeError) as exc:
        print(f"flowdet: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader stopped reading (`flowdet scenarios | head`): nothing of ours failed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's exit flush then writes nowhere
        return 0
    except OSError as exc:  # a path that cannot be read or written: name it, no traceback
        out = getattr(args, "out", None)  # an error naming no file (a full disk) arose writing the command's output
        where = exc.filename or (f"{out} (while writing it)" if out else "")
        print(f"flowdet: error: {where}{': ' if where else ''}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print("flowdet: interrupted; nothing was left half-written", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130


if __name__ == "__main__":
    raise SystemExit(main())
