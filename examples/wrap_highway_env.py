"""Wrap a plain highway-env environment with flowdet and read perception out of ``info``.

    python examples/wrap_highway_env.py [--steps 150] [--policy lyapunov]

Each step renders the ego camera, picks ODN or Hybrid (Lyapunov drift-plus-penalty on the
compute queue), and reports the detections, the decision and the frame's scores against ground
truth in ``info["flowdet"]``. Prints recall and precision per ego regime, the share of Hybrid, and
queue statistics.
"""

from __future__ import annotations

import argparse
from collections import Counter

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-v0)

from flowdet_plugin import FlowDetPerception
from renderers import CameraRig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--policy", default="lyapunov", help="lyapunov, literal, odn or hybrid")
    parser.add_argument("--seed", type=int, default=7, help="held-out seed (< 10000)")
    args = parser.parse_args()

    # one camera frame per simulation tick (docs/design.md §3); highway-env's own viewer stays off
    env = gym.make(
        "highway-v0",
        render_mode=None,
        config={"policy_frequency": 15, "simulation_frequency": 15, "vehicles_count": 30, "duration": 60},
    )
    env = FlowDetPerception(
        env,
        policy=args.policy,
        rig=CameraRig(width=320, height=192, hfov_deg=70.0, mount=(1.0, 0.0, 1.4), pitch_deg=2.0, near=0.3, far=250.0),
    )
    obs, info = env.reset(seed=args.seed)
    tally, chosen, backlog = Counter(), Counter(), []
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(1)  # IDLE: keep lane and speed
        fd = info["flowdet"]
        regime = fd["frame"]["regime"]
        for key in ("objects", "found", "correct", "detections", "overlapped", "ignored"):
            tally[(regime, key)] += fd["scores"][key]
        chosen[(regime, fd["decision"]["action"])] += 1
        backlog.append(fd["decision"]["backlog_after"])
        if terminated or truncated:
            break
    env.close()
    for regime in sorted({r for r, _ in tally}):
        judged = tally[(regime, "detections")] - tally[(regime, "overlapped")] - tally[(regime, "ignored")]
        frames = sum(n for (r, _), n in chosen.items() if r == regime)
        print(
            f"{regime:10s} frames {frames:4d}  recall "
            f"{tally[(regime, 'found')] / max(1, tally[(regime, 'objects')]):.3f}  "
            f"precision {tally[(regime, 'correct')] / max(1, judged):.3f}  Hybrid share "
            f"{chosen[(regime, 'hybrid')] / max(1, frames):.2f}"
        )
    print(f"queue backlog [frames]: time-average {sum(backlog) / len(backlog):.2f}, max {max(backlog):.2f}")


if __name__ == "__main__":
    main()
