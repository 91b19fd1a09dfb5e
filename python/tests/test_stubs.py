"""The type stubs match the compiled module: mypy's stubtest checks every name, class member
and signature of ``mote._mote`` against ``_mote.pyi``."""

import subprocess
import sys
from pathlib import Path


def test_stubs_match_the_binary():
    allowlist = Path(__file__).with_name("stubtest_allowlist.txt")
    command = [
        sys.executable, "-m", "mypy.stubtest", "mote._mote", "--concise",
        "--allowlist", str(allowlist),
        # PEP 800's @disjoint_base is not in the typing modules of the Pythons we support.
        "--ignore-disjoint-bases",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
