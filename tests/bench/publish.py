"""Where a benchmark's results go: its JSON file and its table in docs/benchmarks.md.

Every benchmark ends with ``publish(...)``: the JSON keeps everything it measured (with the
date and the machine), and docs/benchmarks.md gets the benchmark's table, replaced in place
between ``<!-- bench:<topic> -->`` markers, so the figures there are always the last run's
and nobody copies numbers by hand.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import re
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "benchmarks.md"
DOC_INTRO = """# Benchmarks

Written by the benchmark scripts (`tests/bench/bench_<topic>.py`, all of them:
`bash scripts/run_benchmarks.sh`); each section is replaced by its script's last run. The
machines are shared and noisy: compare the ratios against the baseline measured in the same
run, not absolute seconds across runs. The JSON beside each (`out/bench/<topic>.json`) has
every figure.
"""


def machine() -> dict:
    """What ran the benchmark: enough to tell two machines apart, nothing private."""
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return {"system": platform.platform(), "cpu": cpu, "cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__, "load_average": load}


def _cell(row: dict, key, fmt: str) -> str:
    value = key(row) if callable(key) else row.get(key)
    if value is None:
        return ""
    if isinstance(value, float) and not np.isfinite(value):
        return "-"
    try:
        return format(value, fmt)
    except (TypeError, ValueError):
        return str(value)


def markdown_table(rows: list[dict], columns) -> str:
    """``columns``: (header, key or callable of a row, format spec) per column."""
    lines = ["| " + " | ".join(h for h, _, _ in columns) + " |",
             "| " + " | ".join("---" for _ in columns) + " |"]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row, k, f) for _, k, f in columns) + " |")
    return "\n".join(lines)


def publish(topic: str, title: str, payload: dict, columns, *, notes: str = "",
            json_path: str | Path | None = None, doc: Path | None = None) -> Path:
    """Write ``payload`` (which holds ``rows``) as JSON and its table into the benchmarks page.

    ``notes`` (markdown) follows the table: what the baseline is, the targets. Returns the
    JSON path.
    """
    meta = {"date": datetime.date.today().isoformat(), "machine": machine(),
            "command": " ".join([Path(sys.argv[0]).as_posix()] + sys.argv[1:])}
    path = Path(json_path) if json_path else REPO / "out" / "bench" / f"{topic}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": topic, "meta": meta, **payload}, indent=1,
                               default=float))
    m = meta["machine"]
    load = ", ".join(f"{x:.1f}" for x in m["load_average"]) if m["load_average"] else "n/a"
    section = "\n".join([
        f"<!-- bench:{topic} -->",
        f"## {title}",
        f"`{meta['command']}`, {meta['date']}, on {m['cpus']} x {m['cpu']} ({m['system']}; "
        f"Python {m['python']}, numpy {m['numpy']}; load average {load}).",
        "",
        markdown_table(payload["rows"], columns),
        "",
        notes.strip(),
        f"<!-- /bench:{topic} -->",
    ]).replace("\n\n<!-- /bench", "\n<!-- /bench")
    doc = doc or DOC
    text = doc.read_text() if doc.exists() else DOC_INTRO
    pattern = re.compile(rf"<!-- bench:{re.escape(topic)} -->.*?<!-- /bench:{re.escape(topic)} -->",
                         re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    doc.write_text(text)
    shown = doc.relative_to(REPO) if doc.is_relative_to(REPO) else doc
    print(f"wrote {path} and the '{topic}' section of {shown}")
    return path
