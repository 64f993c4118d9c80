"""Every benchmark script still runs: it imports what it names, builds its options and compiles without a
warning (`python bench/X.py --help`, exit 0). A benchmark is run by hand, hours apart from the suite; without
this a moved module or a typo stays hidden until the next measurement (bench/physics_sanity.py once failed
with ImportError for days; bench/search.py held a string it would have called)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPTS = sorted(p.name for p in (REPO / "bench").glob("*.py") if not p.name.startswith("_"))


def test_every_bench_script_is_listed():
    assert {"learning.py", "physics.py", "search.py", "reality_gap.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_bench_script_starts(script: str):
    out = subprocess.run([sys.executable, "-W", "error::SyntaxWarning", str(REPO / "bench" / script), "--help"],
                         cwd=REPO, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "usage:" in out.stdout and "Traceback" not in out.stderr, out.stdout[-500:] + out.stderr[-500:]


def test_a_scoreboard_row_with_an_unknown_option_is_refused_with_the_format():
    """bench/learning.py --row: an unknown option or a non-integer is refused before any search, naming the
    format (run as a user runs it: tests never import bench/)."""
    for bad in ("x=svm+width=3", "x=svm+leaf=two"):
        out = subprocess.run([sys.executable, str(REPO / "bench" / "learning.py"), "--scoreboard", "1", "--row", bad],
                             cwd=REPO, capture_output=True, text=True, timeout=180)
        assert out.returncode != 0 and "expected LABEL=RANKER" in out.stderr and "+leaf=K" in out.stderr, out.stderr[-1000:]
        assert "field 9090" not in out.stderr   # nothing ran
