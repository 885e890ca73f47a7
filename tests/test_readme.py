"""The README's Python example runs as printed (a fresh interpreter, in an empty folder)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_python_example_runs_as_printed(tmp_path):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python"):text.index("## Documentation")]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    proc = subprocess.run([sys.executable, "-c", blocks[0]], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    metrics = eval(lines[0], {"nan": float("nan"), "None": None})  # the evaluation's dict, as printed
    assert 0.5 <= metrics["roc_auc"] <= 1.0 and 9 <= metrics["n_recordings"] <= 10
    median, lo, hi = map(float, re.findall(r"[-+0-9.eE]+", lines[1]))
    assert 0 < lo <= median <= hi
