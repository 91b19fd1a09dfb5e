"""The Python examples in examples/ run (each checks its own result)."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("script, args, expect", [
    ("bouncing_balls.py", [], "closed form"),
    ("hanging_cloth.py", ["--n", "12", "--seconds", "1"], "Newton iterations/step"),
    ("stiff_chain.py", [], "diverged at step"),
    ("adaptive_bounce.py", [], "Tsit5, rtol 1e-10: largest error"),
])
def test_example_runs(script, args, expect):
    out = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert expect in out.stdout, out.stdout
