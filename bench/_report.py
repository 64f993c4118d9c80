"""Benchmarks write their numbers into docs/performance.md between markers, one section per benchmark,
so every number there comes from a run of the code that produced it, with the machine it ran on."""
from __future__ import annotations

import json
import os
import platform
import re
import subprocess
from datetime import datetime, timezone
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PERFORMANCE = REPO / "docs" / "performance.md"
RESULTS = REPO / "bench" / "results"


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                                text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    return (f"{os.cpu_count()} cores, {cpu}, {numpy_simd()}, Python {platform.python_version()}, "
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, commit {commit}")


def numpy_simd() -> str:
    """The SIMD targets numpy's functions dispatch to here (numpy.lib.introspect). A plan is reproducible bit for
    bit only where these match: numpy's AVX-512 kernels round some results differently from its AVX2 ones, and a
    plan diverges from the first bit that differs (docs/results.md, "Reproducing a record")."""
    try:
        from numpy.lib.introspect import opt_func_info
    except ImportError:          # numpy < 2.0
        return "numpy SIMD unknown"
    targets = {v["current"] for f in opt_func_info().values() for v in f.values()}
    return "numpy SIMD " + "/".join(sorted(t for t in targets if not t.startswith("baseline")) or ["baseline"])


def write_section(name: str, markdown: str, results: dict | None = None, doc: Path = PERFORMANCE) -> None:
    """Replace (or append) the `name` section of `doc` (docs/performance.md); keep the raw numbers as JSON too."""
    doc.parent.mkdir(parents=True, exist_ok=True)
    text = doc.read_text() if doc.exists() else "# Performance\n\nEvery number below was written by the benchmark named in its section.\n"
    begin, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    block = f"{begin}\n{markdown.rstrip()}\n\n_Measured on: {machine()}._\n{end}"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    doc.write_text(text)
    if results is not None:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / f"{name}.json").write_text(json.dumps(results, indent=2, allow_nan=False) + "\n")


def table(rows: list[list[object]], header: list[str]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)
