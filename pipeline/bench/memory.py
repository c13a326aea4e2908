"""Peak-memory measurement shared by the benchmarks: peak RSS growth of one call in a fresh process.

Linux only (``/proc``): where it is unavailable the figures are ``None``, never a guess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any


def status_kib(field: str) -> int | None:
    """A ``/proc/self/status`` field in KiB (``VmRSS``, ``VmHWM``), or None off Linux."""
    try:
        with open("/proc/self/status") as stream:
            for line in stream:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def reset_peak_rss() -> None:
    """Reset the kernel's peak-RSS counter (Linux >= 4.0), so VmHWM measures from now."""
    try:
        with open("/proc/self/clear_refs", "w") as stream:
            stream.write("5")
    except OSError:
        pass


def peak_growth_bytes(before_kib: int | None) -> int | None:
    """Peak RSS since :func:`reset_peak_rss` minus ``before_kib`` [bytes]."""
    peak = status_kib("VmHWM")
    return None if before_kib is None or peak is None else (peak - before_kib) * 1024


def probe_in_child(module: str, path: Path, which: str, timeout: float = 1200) -> dict[str, Any]:
    """Run ``module._memory_probe(path, which)`` in a fresh interpreter; its JSON result."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    code = (f"import json; from {module} import _memory_probe; "
            f"print(json.dumps(_memory_probe({str(path)!r}, {which!r})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=timeout)
    if done.returncode != 0:
        return {"peak_bytes": None, "decoded_bytes": None, "error": done.stderr.strip().splitlines()[-1:]}
    return json.loads(done.stdout.strip().splitlines()[-1])
