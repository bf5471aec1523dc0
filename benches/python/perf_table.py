"""Render the latency benchmark's JSON (``cargo bench ... -- --json FILE``) as a Markdown table.

Usage: ``python benches/python/perf_table.py FILE [FILE_NATIVE]``. With a second file (the same
run built with ``-C target-cpu=native``) a column with its median is added. Times in ns.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def table(doc: dict, native: dict | None = None) -> str:
    """Markdown table: one line per case."""
    nat = {c["name"]: c for c in native["cases"]} if native else {}
    head = (
        "| case | n | rows | steps | min | median | p99 | p99.9 | p99.99 | max | ns/row "
        "| floor (pairs) | median/floor | floor (all rows) | median/floor all | > 2 us |"
    )
    sep = "|" + "---|" * 16
    if native:
        head += " median native |"
        sep += "---|"
    lines = [head, sep]
    for c in doc["cases"]:
        line = (
            f"| {c['name']} | {c['n']} | {c['rows']} | {c['steps']:,} | {c['min_ns']} "
            f"| {c['median_ns']:.0f} | {c['p99_ns']:.0f} | {c['p999_ns']:.0f} "
            f"| {c['p9999_ns']:.0f} | {c['max_ns']:,} | {c['median_ns_per_row']:.2f} "
            f"| {c['floor_median_ns']:.0f} | {c['median_over_floor']:.2f} "
            f"| {c['floor_all_rows_median_ns']:.0f} | {c['median_over_floor_all_rows']:.2f} "
            f"| {c['above_2us_fraction']:.1e} |"
        )
        if native:
            n = nat.get(c["name"])
            line += f" {n['median_ns']:.0f} |" if n else " - |"
        lines.append(line)
    return "\n".join(lines)


def main() -> None:
    """Print the table for the file(s) on the command line."""
    docs = [json.loads(Path(p).read_text()) for p in sys.argv[1:3]]
    print(table(docs[0], docs[1] if len(docs) > 1 else None))


if __name__ == "__main__":
    main()
