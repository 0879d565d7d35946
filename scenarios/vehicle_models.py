"""Vehicle models the traffic is drawn from: class, size and the mix they are sampled in.

Sizes are a small discrete set (not a continuum) so that renderer bodies can be pooled and reused
per model: a long run never grows the number of distinct meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class VehicleModel:
    """A vehicle model: ``category`` (car/truck/bus) and outer size [m]."""

    name: str
    category: str
    length: float  # [m]
    width: float  # [m]
    height: float  # [m]


VEHICLE_MODELS: tuple[VehicleModel, ...] = (
    VehicleModel(name="compact", category="car", length=4.2, width=1.80, height=1.45),
    VehicleModel(name="sedan", category="car", length=4.8, width=1.85, height=1.45),
    VehicleModel(name="suv", category="car", length=4.9, width=1.95, height=1.75),
    VehicleModel(name="van", category="car", length=5.2, width=2.00, height=2.00),
    VehicleModel(name="box_truck", category="truck", length=8.5, width=2.45, height=3.30),
    VehicleModel(name="semi_truck", category="truck", length=12.0, width=2.50, height=3.80),
    VehicleModel(name="city_bus", category="bus", length=12.0, width=2.55, height=3.20),
)

CATEGORIES: tuple[str, ...] = ("car", "truck", "bus")

BODY_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.80, 0.10, 0.10),
    (0.10, 0.25, 0.70),
    (0.90, 0.90, 0.88),
    (0.12, 0.12, 0.13),
    (0.55, 0.56, 0.58),
    (0.85, 0.55, 0.10),
    (0.15, 0.45, 0.20),
    (0.95, 0.80, 0.15),
    (0.40, 0.15, 0.45),
    (0.35, 0.22, 0.12),
    (0.25, 0.60, 0.75),
    (0.70, 0.72, 0.75),
)


def models_of(category: str) -> tuple[VehicleModel, ...]:
    """The vehicle models of ``category``, in catalogue order."""
    return tuple(m for m in VEHICLE_MODELS if m.category == category)


def sample_model(rng: np.random.Generator, class_mix: dict[str, float]) -> VehicleModel:
    """Draw a category by ``class_mix`` weight, then a model of that category uniformly."""
    cats = [c for c in CATEGORIES if class_mix.get(c, 0.0) > 0]
    weights = np.array([class_mix[c] for c in cats], dtype=float)
    category = cats[int(rng.choice(len(cats), p=weights / weights.sum()))]
    options = models_of(category)
    return options[int(rng.integers(len(options)))]


def sample_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A body colour (RGB in [0, 1]) drawn uniformly from ``BODY_COLOURS``."""
    return BODY_COLOURS[int(rng.integers(len(BODY_COLOURS)))]
