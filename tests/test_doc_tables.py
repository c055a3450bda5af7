"""Timing tables in README.md and docs/ are the benchmarks' own (scripts/doc_tables.py)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_doc_tables_match_the_benchmark_files():
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "doc_tables.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_there_are_generated_tables():
    text = (ROOT / "README.md").read_text()
    assert text.count("<!-- table: benchmarks/") >= 2
