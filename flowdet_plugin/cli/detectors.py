"""``flowdet train-detector``, ``calibrate-detector``, ``eval-detector`` and ``export-onnx``."""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from flowdet_plugin.cli.common import OVERWRITE_HELP, _described, _given_fields, _parse_seeds
from flowdet_plugin.common.camera_size import parse_camera_size
from flowdet_plugin.export.staging import check_output_dir, folder_name, staged_output_dir, staged_output_files
from scenarios.catalogue import load_scenario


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


def _add_train_detector(sub) -> None:
    """``flowdet train-detector`` and its options (help texts: ``TrainConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import TrainConfig

    described = functools.partial(_described, model=TrainConfig)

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


def _cmd_eval_detector(args: argparse.Namespace) -> int:
    from flowdet_plugin.detectors.registry import open_detector
    from flowdet_plugin.training.config import EvalConfig
    from flowdet_plugin.training.detection_range import detection_ranges, range_summary
    from flowdet_plugin.training.evaluate import metrics_table, run_detectors, score, write_evaluation

    cfg = EvalConfig(**_given_fields(args, EvalConfig))
    out = Path(args.out)
    check_output_dir(out, args.overwrite)
    model = open_detector(cfg.model, cfg.device, numerics=cfg.numerics)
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
            metrics["numerics"] = cfg.numerics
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


def _add_eval_detector(sub) -> None:
    """``flowdet eval-detector`` and its options (help texts: ``EvalConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import EvalConfig

    described = functools.partial(_described, model=EvalConfig)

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
    evaluate.add_argument("--numerics", choices=("exact", "native"), help=described("numerics"))
    evaluate.add_argument(
        "--out",
        required=True,
        help="output directory (metrics.json, detections.coco.json, annotations.coco.json, and range.json with "
        "--range-seeds; one folder per size)",
    )
    evaluate.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    evaluate.set_defaults(func=_cmd_eval_detector)


def _cmd_export_onnx(args: argparse.Namespace) -> int:
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.detectors.onnx_adapter import declaration_path, export_onnx, is_flowdet_export

    out = Path(args.out)
    try:
        size = parse_camera_size(args.input_size) if args.input_size else None
    except ValueError as exc:
        raise ValueError(f"--input-size: {exc}") from None
    detector = load_detector(args.model, "cpu").at_input_size(size)
    files = [out, declaration_path(out)]
    with staged_output_files(
        files, args.overwrite, written_by_flowdet=is_flowdet_export, command="export-onnx"
    ) as stage:
        export_onnx(detector, stage / out.name)
    print(f"wrote {out} and {files[1]}")
    return 0


def _add_export_onnx(sub) -> None:
    """``flowdet export-onnx`` and its options."""
    export = sub.add_parser("export-onnx", help="export a detector to ONNX with its layout declaration")
    export.add_argument("--model", default="tiny", help="tiny, complex or a .safetensors file")
    export.add_argument(
        "--input-size",
        metavar="WxH",
        help="the graph's input size [px], multiples of the largest stride (default: as trained; the paper pair's "
        "actions read 480x288)",
    )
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


def _cmd_calibrate_detector(args: argparse.Namespace) -> int:
    from flowdet_plugin.detectors.model import weights_path
    from flowdet_plugin.training.integer_calibration import calibrate_weights

    integer = calibrate_weights(weights_path(args.model), Path(args.out), Path(args.cache), workers=args.workers)
    levels = ", ".join(f"{k} {v:.3g}" for k, v in list(integer["ranges"].items())[:3])
    print(f"wrote {args.out}: integer ranges of {len(integer['ranges'])} convolutions ({levels}, ...)")
    return 0


def _add_calibrate_detector(sub) -> None:
    """``flowdet calibrate-detector`` and its options."""
    calibrate = sub.add_parser(
        "calibrate-detector",
        help="copy a weights file with the integer ranges its exact numerics need, calibrated on training images",
    )
    calibrate.add_argument("--model", default="tiny", help="tiny, complex or a .safetensors file")
    calibrate.add_argument("--out", required=True, help="the new .safetensors file (must not exist)")
    calibrate.add_argument("--cache", default="runs/cache/detector_data", help="rendered-data cache directory")
    calibrate.add_argument("--workers", type=int, default=0, help="render processes (default: one per core)")
    calibrate.set_defaults(func=_cmd_calibrate_detector)
