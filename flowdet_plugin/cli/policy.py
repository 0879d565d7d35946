"""``flowdet train-policy``: the REINFORCE baseline trained on recorded traces."""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

from flowdet_plugin.cli.common import _described, _given_fields
from flowdet_plugin.export.staging import staged_output_files
from scenarios.catalogue import load_scenario

DEFAULT_POLICY_OUT = "runs/reinforce.safetensors"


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


def _add_train_policy(sub) -> None:
    """``flowdet train-policy`` and its options (help texts: ``PolicyTrainingConfig``'s field descriptions)."""
    from flowdet_plugin.training.reinforce_config import PolicyTrainingConfig

    described = functools.partial(_described, model=PolicyTrainingConfig)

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
