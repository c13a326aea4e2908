"""Progress bars (tqdm) for long runs: one per stage, on stderr, only on a terminal unless asked.

``enabled``: True (always), False (never), None (when stderr is a terminal).
A disabled bar costs nothing (tqdm's ``disable=True``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def wanted(enabled: bool | None) -> bool:
    """Whether bars are shown: ``enabled``, or for None whether stderr is a terminal."""
    if enabled is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    return bool(enabled)


def bar(items: Iterable[T], stage: str, enabled: bool | None, total: int | None = None) -> Iterator[T]:
    """``items`` with a tqdm bar named after the stage (chunks of a chunked stage)."""
    if not wanted(enabled):
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, desc=stage, total=total, unit="chunk", file=sys.stderr, leave=False,
                    dynamic_ncols=True)


class StageBar:
    """One bar over a run's stages; :meth:`done` after each stage with its name."""

    def __init__(self, stages: int, enabled: bool | None) -> None:
        self._bar = None
        if wanted(enabled):
            from tqdm import tqdm

            self._bar = tqdm(total=stages, desc="run", unit="stage", file=sys.stderr, dynamic_ncols=True)

    def done(self, name: str, seconds: float) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(f"{name} {seconds:.1f} s")
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


__all__ = ["bar", "StageBar", "wanted"]
