"""examples/open_loop.py runs as a user would run it and prints figures consistent with the plant."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_open_loop_example_runs_and_reports_the_tyre_limit(fmus):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "open_loop.py")], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    driving, limit = map(float, re.search(r"peak acceleration\s+([\d.]+) m/s\^2 driving \(tyre limit "
                                          r"with load transfer ([\d.]+)\)", r.stdout).groups())
    assert 0.9 * limit < driving <= 1.01 * limit          # full voltage reaches the friction limit
    assert "15.00 A" in r.stdout                          # and the amplifier's current limit
