"""The comparison table of ``flowdet compare``: one row per policy, shared by compare.md and report.html."""

from __future__ import annotations


def _of(bound: dict | None, best_key: str) -> str:
    """'found / best = fraction' of a bound record, or n/a."""
    if bound is None:
        return "n/a"
    return f"{bound['found']} / {bound[best_key]:.0f} = {bound['fraction']}"


POLICY_HEADER = (
    "policy",
    "recall",
    "precision",
    "TPR",
    "timely recall",
    "timely precision",
    "sAP50",
    "miss",
    "mean lag [frames]",
    "Q time-average",
    "Q max",
    "dropped",
    "switches",
    "Hybrid share",
    "found / offline optimum",
    "timely found / ceiling",
    "decision FLOPs",
)


def policy_rows(results: dict) -> list[list]:
    """One row of ``POLICY_HEADER`` per policy of a comparison's ``policies`` record (Markdown and the report)."""
    rows = []
    for policy, s in results.items():
        c, t = s["overall"]["capture"], s["overall"]["timely"]
        rows.append(
            [
                policy,
                c["recall"],
                c["precision"],
                c["tpr"],
                t["recall"],
                t["precision"],
                s["streaming"]["overall"]["sAP50"],
                s["streaming"]["overall"]["miss"],
                s["streaming"]["overall"]["mean_lag_frames"],
                s["queue"]["time_average"],
                s["queue"]["max"],
                s["queue"]["dropped_frames"],
                s["switches"],
                s["action_share"].get("hybrid", 0.0),
                _of(s["offline_optimum"], "score"),
                _of(s["timely_ceiling"], "upper"),
                s["decision_flops"],
            ]
        )
    return rows


def policy_notes(results: dict, scheduler: str) -> str:
    """What the columns of ``POLICY_HEADER`` mean, with this comparison's timely ceiling."""
    ceiling = next(iter(results.values()))["timely_ceiling"]
    return (
        "Hybrid share: fraction of the processed frames run with flow (latest skips frames overtaken while "
        "the processor was busy). Timely: each result scored against the frame at which it is available. sAP50: "
        "streaming AP (every frame answered by the newest result available at its time; miss = frames with none "
        "yet; lag = frames between a frame and the one its answer was computed on). Offline optimum: the most "
        "vehicles found by any choice of action per frame that spends the policy's own total compute, knowing the "
        "ground truth (docs/design.md §4.2; fifo only, where every frame is processed). Timely ceiling: no per-frame "
        f"schedule of the actions finds more vehicles timely (summed over its results) than {ceiling['upper']:.0f} "
        f"(a bound over the {scheduler} scheduler's state in bins of {ceiling['bin_frames']} frames); a real "
        f"schedule found {ceiling['achieved']:.0f} (gap {ceiling['gap']:.0f}). The ceiling and each policy's found "
        "beside it count the results as computed, not forecast; a result available after the clip's last frame "
        "finds nothing."
    )
