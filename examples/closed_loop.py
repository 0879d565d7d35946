"""Drive the lead_brake scenario closed-loop: the ego's ACC sees the lead only through flowdet.

    python examples/closed_loop.py [--policy lyapunov] [--seed 3] [--frames 330]

Each frame is rendered, ODN or Hybrid runs on it (chosen by the policy on the compute queue), and
the result reaches the ACC only after its queueing + processing delay.
The reference ACC ranges the lead from its box (ground-plane geometry), tracks it with a Kalman filter and
requests an acceleration, which the ego's brake / drive actuator applies.
Prints the scenario's criteria (no collision, time-to-collision, gap, queue, timely recall) and
writes closed_loop.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flowdet_plugin.closedloop.criteria import evaluate, measure, outcome
from flowdet_plugin.closedloop.plot import plot_closed_loop
from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
from flowdet_plugin.selection.config import DEFAULT_POLICY
from scenarios.catalogue import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--policy", default=DEFAULT_POLICY, help="lyapunov (default), lyapunov_timely, literal or an action's name"
    )
    parser.add_argument("--seed", type=int, default=3, help="held-out seed (< 10000)")
    parser.add_argument("--frames", type=int, help="default: the scenario's 22 s")
    parser.add_argument("--out", default="runs/closed_loop_example")
    args = parser.parse_args()

    trace, summary = run_closed_loop(
        ClosedLoopConfig(scenario="lead_brake", seed=args.seed, policy=args.policy, frames=args.frames)
    )
    results = evaluate(load_scenario("lead_brake").criteria, measure(trace, summary))
    for r in results:
        print(r.message())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_closed_loop(trace, out / "closed_loop.png")
    print(
        f"{outcome([r.to_record() for r in results]).upper()}; queue time-average "
        f"{summary['queue']['time_average']} frames; wrote {out / 'closed_loop.png'}"
    )


if __name__ == "__main__":
    main()
