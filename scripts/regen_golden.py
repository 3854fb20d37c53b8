#!/usr/bin/env python3
"""Regenerate the golden images of the browser tests (``tests/golden/*.png``).

Renders every reference aircraft with the app in headless Chromium, exactly as
``tests/test_browser.py::test_reference_aircraft_render`` does (same presets, same size), and
writes ``tests/golden/<aircraft>_<view>.png``.  Run it after an *intended* change of the scene's
look, look at the images (``git diff`` shows them as binary; open them), and commit them.

    python scripts/regen_golden.py            # all reference aircraft
    python scripts/regen_golden.py 5seg_vtail # one of them
    python scripts/regen_golden.py --check    # compare only, exit 1 if any is off

Needs a Chromium (``apt-get install -y chromium``) and Playwright (``pip install playwright``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_browser import (  # noqa: E402  (the test file holds the single definition)
    AIRCRAFT,
    GOLDEN,
    GOLDEN_FRACTION,
    GOLDEN_MEAN,
    GOLDEN_SIZE,
    GOLDEN_VIEWS,
    TIMEOUT,
)

from app.screenshot import Browser, compare_images, render_views, write_png  # noqa: E402

REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("aircraft", nargs="*", help=f"any of {', '.join(REFERENCE)} (default: all)")
    ap.add_argument("--check", action="store_true", help="compare with the stored images only")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.aircraft) - set(REFERENCE))
    if unknown:
        ap.error(f"unknown aircraft: {', '.join(unknown)}")
    import imageio.v3 as iio

    bad = 0
    with Browser() as browser:
        for name in args.aircraft or REFERENCE:
            t0 = time.perf_counter()
            imgs = render_views(
                AIRCRAFT / f"{name}.toml", GOLDEN_VIEWS, GOLDEN_SIZE, TIMEOUT, browser=browser
            )
            for view, img in imgs.items():
                path = GOLDEN / f"{name}_{view}.png"
                if path.exists():
                    mean, frac = compare_images(img, iio.imread(path)[..., :3])
                    diff = f"mean |diff| {mean:.2f}, {100 * frac:.2f} % pixels off"
                    if mean > GOLDEN_MEAN or frac > GOLDEN_FRACTION:
                        bad += 1
                        diff += "  ** OUT OF TOLERANCE **"
                else:
                    diff = "new"
                    bad += 1
                if not args.check:
                    write_png(img, path)
                print(f"{path.relative_to(ROOT)}: {diff} ({time.perf_counter() - t0:.1f} s)")
    return 1 if (args.check and bad) else 0


if __name__ == "__main__":
    sys.exit(main())
