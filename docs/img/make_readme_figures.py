"""Regenerate the README's screenshots from the current code.

    python docs/img/make_readme_figures.py                     # runs the quickstart in a temp folder
    python docs/img/make_readme_figures.py --from out/quickstart   # uses a finished quickstart run

Renders the quickstart's evaluation report and RUL fleet report with headless Chromium
(``--chromium``, default /usr/bin/chromium) into docs/img/quickstart-evaluation-report.png and
docs/img/quickstart-rul-report.png.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IMG = ROOT / "docs" / "img"
#: screenshot -> (the report inside the quickstart's output folder, window size)
FIGURES = {"quickstart-evaluation-report.png": ("evaluation/evaluation.html", "1000,1400"),
           "quickstart-rul-report.png": ("rul/fleet.html", "1000,1300")}


def run_quickstart(workdir: Path) -> Path:
    """``phm run pipelines/quickstart.toml`` with ``workdir`` as the current folder; its output folder."""
    subprocess.run([sys.executable, "-m", "phm.cli", "run", str(ROOT / "pipelines" / "quickstart.toml")],
                   cwd=workdir, check=True)
    return workdir / "out" / "quickstart"


def screenshot(chromium: str, page: Path, png: Path, window_size: str) -> None:
    """``page`` rendered by headless Chromium into ``png``."""
    if not page.is_file():
        sys.exit(f"{page}: not found; is this a finished quickstart output folder?")
    profile = tempfile.mkdtemp(prefix="chromium-")
    try:
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--hide-scrollbars",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={profile}", f"--window-size={window_size}", f"--screenshot={png}",
                        page.resolve().as_uri()], check=True, capture_output=True, timeout=120)
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    print(f"wrote {png}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--from", dest="source", type=Path,
                        help="a finished quickstart output folder (default: run the quickstart in a temp folder)")
    parser.add_argument("--chromium", default="/usr/bin/chromium", help="the Chromium executable")
    args = parser.parse_args()
    if shutil.which(args.chromium) is None:
        sys.exit(f"--chromium: {args.chromium!r} is not an executable; install Chromium or name it")
    with tempfile.TemporaryDirectory(prefix="quickstart-") as tmp:
        source = args.source or run_quickstart(Path(tmp))
        for png, (page, size) in FIGURES.items():
            screenshot(args.chromium, source / page, IMG / png, size)


if __name__ == "__main__":
    main()
