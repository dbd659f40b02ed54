"""Render the leaderboard's HTML page and take a screenshot of it in headless Chromium.

    python scripts/screenshot_leaderboard.py [--db results/leaderboard.sqlite] [--out results/html]
        [--shot results/html/screenshot.png] [--width 1280] [--height 2400] [--env ID]

Writes the page (``cj-envs leaderboard --format html``) into ``--out``, opens it from disk in
Chromium (``chromium``, ``chromium-browser`` or ``google-chrome`` on PATH; on Debian
``apt-get install chromium``) and saves a ``--width`` × ``--height`` screenshot. Exits 2 with one
line when no browser is found.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def screenshot(page: Path, shot: Path, *, width: int = 1280, height: int = 2400, browser: str | None = None) -> Path:
    """Save a screenshot of ``page`` (a local HTML file) taken by headless Chromium to ``shot``."""
    browser = browser or next((b for b in BROWSERS if shutil.which(b)), None)
    if browser is None:
        raise FileNotFoundError(f"no headless browser found (tried {', '.join(BROWSERS)}); apt-get install chromium")
    shot.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--screenshot={shot.resolve()}", f"--window-size={width},{height}", page.resolve().as_uri()],
                   check=True, capture_output=True, timeout=180)
    return shot


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--db", default="results/leaderboard.sqlite")
    p.add_argument("--out", default="results/html")
    p.add_argument("--shot", default=None, help="default <out>/screenshot.png")
    p.add_argument("--env", default=None)
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=2400)
    args = p.parse_args(argv)
    from cj_envs.leaderboard import Leaderboard

    lb = Leaderboard(args.db)
    if not lb.exists():
        print(f"no leaderboard store at {args.db}", file=sys.stderr)
        return 2
    page = lb.html(args.out, args.env, intro=f"Generated from {args.db} by scripts/screenshot_leaderboard.py")
    try:
        shot = screenshot(page, Path(args.shot or Path(args.out) / "screenshot.png"), width=args.width,
                          height=args.height)
    except FileNotFoundError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(f"page {page}\nscreenshot {shot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
