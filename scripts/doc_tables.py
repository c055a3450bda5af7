"""Put the benchmark tables into README.md and docs/*.md from benchmarks/*.md (which the
benchmark scripts write from their JSON), between markers, so that no timing table is
copied by hand::

    <!-- table: benchmarks/bench_rod.md -->
    | ... |            (replaced by the table of benchmarks/bench_rod.md)
    <!-- end table -->

``python scripts/doc_tables.py`` rewrites them; ``--check`` exits 1 if any is stale (a test
runs it).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(<!-- table: (?P<src>\S+) -->\n)(?P<body>.*?)(<!-- end table -->)", re.S)


def table_of(src: Path) -> str:
    """The Markdown table lines of a benchmark's .md file."""
    lines = [ln for ln in src.read_text().splitlines() if ln.startswith("|")]
    if not lines:
        raise ValueError(f"{src}: no table")
    return "\n".join(lines) + "\n"


def render(text: str) -> str:
    return BLOCK.sub(lambda m: m.group(1) + table_of(ROOT / m.group("src")) + m.group(4), text)


def main(argv: list[str]) -> int:
    stale = []
    for doc in DOCS:
        text = doc.read_text()
        new = render(text)
        if new != text:
            stale.append(doc.name)
            if "--check" not in argv:
                doc.write_text(new)
    if stale:
        print(("stale tables in " if "--check" in argv else "updated ") + ", ".join(stale))
    return 1 if stale and "--check" in argv else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
