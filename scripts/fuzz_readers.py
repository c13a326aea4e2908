"""Fuzz the MCAP reader with 10,000+ mutated files (the suite runs 1,600 of the same).

Runs ``tests/ingest/test_fuzz_mcap.py`` (hypothesis: byte flips, truncations,
insertions, deletions, overwritten runs, chunk swaps / duplicates / drops on
four small valid files) with ``--examples`` examples per test, then prints
the outcome counts.  Exit status 0 means: no exception other than an
IngestError subclass, no damaged file read as ``complete`` with other
samples, no value outside the original samples from a CRC-checked chunk.

    python scripts/fuzz_readers.py              # 4 x 2,600 = 10,400 inputs
    python scripts/fuzz_readers.py --examples 5000
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=2600, help="examples per fuzz test (4 tests)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "outcomes.json"
        env = dict(os.environ, MCAP_FUZZ_EXAMPLES=str(args.examples), MCAP_FUZZ_REPORT=str(report),
                   PYTHONPATH=str(ROOT) + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                               str(ROOT / "tests" / "ingest" / "test_fuzz_mcap.py")], env=env, cwd=ROOT)
        elapsed = time.perf_counter() - started
        outcomes = json.loads(report.read_text()) if report.exists() else {}
    total = reads = 0
    for name, counts in sorted(outcomes.items()):
        n = sum(counts.values())
        reads += n
        total += 0 if "same inputs" in name else n
        by_result: dict[str, int] = {}
        for key, value in counts.items():
            result = key.split(":", 1)[1]
            by_result[result] = by_result.get(result, 0) + value
        print(f"{name:58s} {n:6d}: " + ", ".join(f"{k} {v}" for k, v in sorted(by_result.items())))
    print(f"total {total} mutated inputs ({reads} reads) in {elapsed:.0f} s; pytest exit status {done.returncode}"
          + (" (all properties held)" if done.returncode == 0 else " (FAILED: see the hypothesis report above)"))
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
