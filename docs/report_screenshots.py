"""The docs screenshots of each report page kind: real commands, then headless Chromium.

    python docs/report_screenshots.py                     # about 4 minutes on 2 cores
    python docs/report_screenshots.py --work runs/shots --figures /tmp/figures

Runs ``flowdet run``, ``compare``, ``test-scenarios`` (scenario tests, and the UN R152 suite), ``sweep`` and
``experiment`` into ``--work``
(their own folders there, replaced on a rerun) and writes ``report_<kind>.png`` into ``--figures``:
the top of each page at 1280x800 CSS px.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flowdet_plugin.cli import main as flowdet
from flowdet_plugin.report import REPORT
from flowdet_plugin.report.browser import headless_chromium

ROOT = Path(__file__).resolve().parents[1]
SHOWN_FRAME = 75  # the run page's video is stepped to this frame before the shot


def commands(work: Path) -> dict[str, list[str]]:
    """Each page kind's command; the scenario tests and the sweep resume into their folders."""
    return {
        "run": "run stop_and_go --frames 150 --overwrite".split() + ["--out", str(work / "run")],
        "compare": "compare stop_and_go --frames 150 --overwrite".split() + ["--out", str(work / "compare")],
        "test_scenarios": "test-scenarios --frames 200 --seed 1 --seed 2".split() + ["--out", str(work / "tests")],
        "suite": "test-scenarios un_r152 --perception ground_truth odn none".split() + ["--out", str(work / "suite")],
        "sweep": ["sweep", str(ROOT / "examples" / "sweep_small.yaml"), "--out", str(work / "sweep")],
        "experiment": "experiment vsweep --frames 60 --seed 4 --overwrite".split()
        + ["--out", str(work / "experiment")],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "report_screenshots")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--height", type=int, default=800, help="CSS px of each page shown (1280 wide)")
    parser.add_argument("--only", nargs="+", help="these page kinds only (default: all)")
    args = parser.parse_args()
    folders = {}
    chosen = commands(args.work)
    unknown = sorted(set(args.only or []) - set(chosen))
    if unknown:
        parser.error(f"--only: unknown {unknown}; choose from {', '.join(chosen)}")
    for kind, argv in chosen.items():
        if args.only and kind not in args.only:
            continue
        status = flowdet(argv)
        if status not in (0, 1):  # test-scenarios exits 1 when a case fails: its page shows that
            raise SystemExit(f"flowdet {' '.join(argv)} exited {status}")
        folders[kind] = Path(argv[argv.index("--out") + 1])
    args.figures.mkdir(parents=True, exist_ok=True)
    with headless_chromium(width=1280, height=args.height) as page:
        for kind, folder in folders.items():
            page.goto((folder / REPORT).resolve().as_uri())
            page.wait_for_load_state("load")
            if kind == "run":
                page.wait_for_function("document.getElementById('video').readyState >= 2")
                page.fill("#frame-input", str(SHOWN_FRAME))
                page.dispatch_event("#frame-input", "change")
                page.wait_for_function(f"document.getElementById('frame-input').value === '{SHOWN_FRAME}'")
                page.wait_for_function("!document.getElementById('video').seeking")
                # the player's loading spinner stays until the frame can be shown and a moment past it
                page.wait_for_function("document.getElementById('video').readyState >= 3")
                page.wait_for_timeout(1000)
                page.evaluate("window.scrollTo(0, 0)")  # stepping the video scrolled it into view
            shot = args.figures / f"report_{kind}.png"
            page.screenshot(path=str(shot))
            print(f"wrote {shot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
