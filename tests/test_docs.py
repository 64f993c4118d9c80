"""Generated docs are current: the committed page equals what its generator writes from the tree."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_committed_reliability_doc_is_current(tmp_path: Path) -> None:
    """docs/reliability.md lists exactly the reliability cases the suite has (regenerate: `make docs`)."""
    out = tmp_path / "reliability.md"
    env = {**os.environ, "SNAKE_RELIABILITY_DOC": str(out)}
    run = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider"],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    committed = (REPO / "docs" / "reliability.md").read_text()
    generated = out.read_text()
    assert "| area | case (test) | expected behaviour |" in generated and generated.count("\n| ") > 100
    assert committed == generated, "docs/reliability.md is not current: run `make docs`"
