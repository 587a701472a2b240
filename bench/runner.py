"""Runs the benchmark groups (bench/bench_<group>.py, each with `run() -> dict`), prints a
table and merges the flat figures into bench/results.json.

Usage: bench/run [GROUP ...]   (no group: all of them)
"""
from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent
RESULTS = BENCH_DIR / "results.json"


def available_groups() -> list[str]:
    return sorted(p.stem[len("bench_"):] for p in BENCH_DIR.glob("bench_*.py"))


def main(argv: list[str]) -> int:
    groups = argv or available_groups()
    unknown = [g for g in groups if g not in available_groups()]
    if unknown:
        print(f"unknown benchmark group(s) {unknown}; available: {available_groups()}", file=sys.stderr)
        return 2
    sys.path.insert(0, str(BENCH_DIR))
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    for group in groups:
        print(f"== bench {group}", flush=True)
        module = importlib.import_module(f"bench_{group}")
        figures = module.run()
        for key, value in figures.items():
            full = key if key.startswith(group + ".") else f"{group}.{key}"
            results[full] = value
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            print(f"  {full:45s} {shown}", flush=True)
        RESULTS.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    print(f"results written to {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
