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


def test_a_scoreboard_row_reads_back_as_the_command_line_it_came_from():
    """bench/learning.py --row: every option parsed, written back the same (a section names its command);
    an unknown option or a non-integer is refused with the format."""
    sys.path.insert(0, str(REPO))
    from bench.learning import Row
    text = "x=svm:models/m.npz+categories+explore=2/7+beam=4+leaf=2+lookahead=1"
    row = Row.parse(text)
    assert (row.ranker, row.model, row.by_category, row.explore, row.pool, row.beam, row.leaf, row.lookahead) == \
        ("svm", "models/m.npz", True, 2, 7, 4, 2, 1)
    assert row.spec() == text and Row.parse("r=random").spec() == "r=random"
    for bad in ("x=svm+leaf=two", "x=svm+width=3", "nolabel"):
        with pytest.raises(SystemExit, match="expected LABEL=RANKER"):
            Row.parse(bad)
