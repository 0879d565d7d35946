"""``flowdet render`` (a labelled clip) and ``flowdet dataset`` (COCO + YOLO data)."""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

from flowdet_plugin.cli.common import OVERWRITE_HELP, _described, _given_fields, _one_process_flag, _parse_seeds
from flowdet_plugin.export.clip_writer import ClipWriter, write_frames
from flowdet_plugin.export.staging import contents, folder_name, staged_output_dir
from flowdet_plugin.sources.clip import SimulatedClip
from renderers import RENDERERS
from scenarios.catalogue import catalogue_names, load_scenario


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


def _add_dataset(sub) -> None:
    """``flowdet dataset`` and its options (help texts: ``DatasetConfig``'s field descriptions)."""
    from flowdet_plugin.training.config import DatasetConfig

    described = functools.partial(_described, model=DatasetConfig)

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
