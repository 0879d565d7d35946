"""Helpers the tests share (not fixtures: those live in conftest.py): small, fast scenes and scenario copies
(seeds < 10000 only), and the repository root."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from flowdet_plugin.types import EgoState, RoadGeometry, SimSnapshot, VehicleState
from renderers import CameraRig
from scenarios.catalogue import load_scenario

ROOT = Path(__file__).resolve().parents[1]  # the repository


def straight_road(length: float = 400.0, half_width: float = 8.0) -> RoadGeometry:
    xs = np.linspace(-50.0, length, 100)
    left = np.column_stack([xs, np.full_like(xs, half_width)])
    right = np.column_stack([xs, np.full_like(xs, -half_width)])
    return RoadGeometry(lane_strips=((left, right),), lines=(), extent=(-50.0, -half_width, length, half_width))


def car(
    track_id: int,
    x: float,
    y: float = 0.0,
    yaw: float = 0.0,
    speed: float = 0.0,
    model=("car", "sedan", 4.8, 1.85, 1.45),
) -> VehicleState:
    category, name, length, width, height = model
    return VehicleState(
        track_id=track_id,
        category=category,
        model=name,
        colour=(0.8, 0.1, 0.1),
        x=x,
        y=y,
        yaw=yaw,
        speed=speed,
        velocity=(speed * np.cos(yaw), speed * np.sin(yaw)),
        length=length,
        width=width,
        height=height,
    )


def snapshot(vehicles, ego_x: float = 0.0, ego_speed: float = 0.0, tick: int = 0) -> SimSnapshot:
    return SimSnapshot(
        tick=tick, t=tick / 15.0, ego=EgoState(x=ego_x, y=0.0, speed=ego_speed, yaw=0.0), vehicles=tuple(vehicles)
    )


RIG = CameraRig(width=320, height=192, hfov_deg=70.0, mount=(1.0, 0.0, 1.4), pitch_deg=2.0, near=0.3, far=250.0)


def small_scenario(folder: Path, base: str = "stop_and_go", file_name: str | None = None, **changes) -> Path:
    """A catalogue scenario at 160x96 with some sections changed, as a YAML file in ``folder``; its path."""
    data = load_scenario(base).model_dump(mode="json")
    data["camera"].update(width=160, height=96)
    for section, fields in changes.items():
        data[section] = {**(data[section] or {}), **fields} if isinstance(fields, dict) else fields
    path = folder / (file_name or f"small_{base}.yaml")
    path.write_text(yaml.safe_dump(data))
    return path


def copy_tree(src: Path, dst: Path) -> Path:
    """A plain copy of the folder ``src`` at ``dst`` (files only, parents made); ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.rglob("*")):
        if p.is_file():
            target = dst / p.relative_to(src)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(p.read_bytes())
    return dst
