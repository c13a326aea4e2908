"""Drawing kit of the report figures: display units, trace styles, the min/max envelope, the figure factory.

Shared by :mod:`pipeline.report.figures` and :mod:`pipeline.report.nonservo_figures`;
the rules (SI data, pint at the edge, display-only downsampling, Agg canvas) are
stated in :mod:`pipeline.report.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

#: The derived-data file of a run folder.
DERIVED_NAME = "derived.parquet"

# display units (pint syntax) per quantity
_P, _DP, _X, _V, _A, _Q = "kPa", "atm", "mm", "mm/s", "m/s**2", "g/s"
_DPI = 90
_WIDE = (9.0, 4.6)

# trace styles: measured thick dark, estimate/prediction coloured, truth thin
_MEASURED = {"color": "0.15", "lw": 1.1}
_ESTIMATE = {"color": "tab:blue", "lw": 1.0}
_TRUTH = {"color": "tab:green", "lw": 0.6, "alpha": 0.8, "zorder": 1.5}
_DESIRED = {"color": "tab:orange", "lw": 1.0, "ls": "--"}
_MARK = {"color": "tab:red", "lw": 1.0, "ls": ":"}


@dataclass(frozen=True)
class ReportFigure:
    """One figure of a report.

    Attributes:
        key: stable id (``pressure_energy``, ``position``, ``bode`` ...), the same for every run of a kind.
        title: heading shown above it.
        figure: the matplotlib figure (Agg canvas attached).
        caption: one or two sentences: what is shown and which summary numbers are marked.
    """

    key: str
    title: str
    figure: Figure
    caption: str


# ---------------------------------------------------------------------------------------------- data


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Display-only min/max envelope of the trace ``y(t)``.

    The samples are split into ``max_points // 2`` consecutive bins of equal sample count; each bin keeps its
    minimum and its maximum sample, in time order, so a one-sample spike survives.  A bin holding NaN also
    keeps its first NaN (in time order), so NaN gaps stay gaps in a plotted line; an all-NaN bin becomes one
    NaN.  Output: at most ``max_points`` points plus one per bin that holds NaN; time non-decreasing (the
    samples' own times, no interpolation).  Inputs of at most ``max_points`` samples come back unchanged.
    Vectorised (one reshape, no Python loop per bin).

    Args:
        t: sample times [s], non-decreasing.
        y: values (any unit), same length.
        max_points: the point budget (>= 2).

    Returns:
        (t, y) of the kept samples (views of the inputs when unchanged).
    """
    t = np.asarray(t)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"envelope: t and y must be 1-D of one length, got {t.shape} and {y.shape}")
    n = y.size
    if max_points < 2:
        raise ValueError(f"envelope: max_points must be >= 2, got {max_points}")
    if n <= max_points:
        return t, y
    nbins = max_points // 2
    size = -(-n // nbins)            # samples per bin (ceil): the last bin may be short
    full = (n // size) * size
    # whole bins as a (rows, size) view (no copy), the short last bin on its own
    picks = [_bin_picks(y[:full].reshape(-1, size), 0)]
    if full < n:
        picks.append(_bin_picks(y[full:].reshape(1, -1), full))
    keep = np.concatenate(picks)
    return t[keep], y[keep]


def _bin_picks(block: np.ndarray, offset: int) -> np.ndarray:
    """Indices (into the whole trace) kept from each row of ``block``: min, max, first NaN, in time order."""
    rows, size = block.shape
    base = offset + np.arange(rows) * size
    nan = np.isnan(block)
    if not nan.any():                # the common case: no masking copies
        i_min, i_max = block.argmin(axis=1), block.argmax(axis=1)
        cand = np.stack([i_min, np.where(i_max != i_min, i_max, -1)], axis=1)
    else:
        i_min = np.where(nan, np.inf, block).argmin(axis=1)
        i_max = np.where(nan, -np.inf, block).argmax(axis=1)
        any_finite = ~nan.all(axis=1)
        any_nan = nan.any(axis=1)
        # three candidates per bin (min, max, first NaN); -1 marks "not kept"
        cand = np.stack([np.where(any_finite, i_min, -1),
                         np.where(any_finite & (i_max != i_min), i_max, -1),
                         np.where(any_nan, nan.argmax(axis=1), -1)], axis=1)
    cand = np.where(cand >= 0, cand + base[:, None], -1)
    cand.sort(axis=1)                # time order inside each bin; the bins are already in time order
    keep = cand.ravel()
    return keep[keep >= 0]


def load_derived(run_dir: Path) -> pd.DataFrame:
    """``run_dir/derived.parquet`` as a DataFrame (SI; float ``time`` column [s] kept as a column).

    The channel units (schema metadata ``pipeline.units``) are in ``frame.attrs["units"]``.
    """
    import json

    import pyarrow.parquet as pq

    from pipeline.errors import BadInputError

    path = Path(run_dir) / DERIVED_NAME
    if not path.is_file():
        raise BadInputError(f"{path}: no derived data (run `python -m pipeline run` to write it)")
    table = pq.read_table(path)
    frame = table.to_pandas()
    meta = table.schema.metadata or {}
    units = meta.get(b"pipeline.units")
    frame.attrs["units"] = json.loads(units) if units else {}
    if "time" not in frame.columns:
        raise BadInputError(f"{path}: no 'time' column")
    frame["time"] = frame["time"].astype(float)
    return frame


def load_plot_data(run_dir: Path) -> Any:
    """What the figures are drawn from: ``envelopes.parquet`` when the run wrote it (a long, streamed log:
    bounded, :mod:`pipeline.report.envelopes`), else :func:`load_derived` (short logs, as before)."""
    from pipeline.report.envelopes import ENVELOPES_NAME, load_envelopes

    if (Path(run_dir) / ENVELOPES_NAME).is_file():
        return load_envelopes(Path(run_dir))
    return load_derived(run_dir)


# ---------------------------------------------------------------------------------------------- helpers


@lru_cache(maxsize=None)
def _factor(si: str, unit: str) -> float:
    """Multiplicative factor SI -> display unit, from pint (all display units here have no offset)."""
    from pipeline.units import ureg

    return float(ureg.Quantity(1.0, si).to(unit).magnitude)


def _fmt(value: Any, si: str, unit: str, digits: int = 2) -> str:
    """A summary number in display units for text on a figure ("n/a" for null)."""
    if value is None or isinstance(value, bool) or not math.isfinite(float(value)):
        return "n/a"
    return f"{float(value) * _factor(si, unit):.{digits}f} {_unit_label(unit)}"


def _unit_label(unit: str) -> str:
    return {"m/s**2": "m/s²", "%": "%"}.get(unit, unit)


def _new_figure(rows: int, cols: int = 1, *, size: tuple[float, float] = _WIDE, sharex: bool | str = True,
                heights: Sequence[float] | None = None) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, dpi=_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False,
                        gridspec_kw={"height_ratios": heights} if heights else None)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.88, bottom=0.1, hspace=0.12, wspace=0.18)
    for ax in axes.ravel():
        # few ticks: creating and drawing tick artists is most of the render time of these figures
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
    return fig, axes


class _Trace:
    """Plot columns of ``derived`` in display units through :func:`envelope`."""

    def __init__(self, derived: pd.DataFrame, max_points: int) -> None:
        self.derived = derived
        self.max_points = max_points
        self.t = derived["time"].to_numpy(dtype=float) if "time" in derived else np.zeros(0)

    @property
    def columns(self) -> list[str]:
        return [str(c) for c in self.derived.columns]

    def has(self, *names: str) -> bool:
        return all(n in self.derived.columns for n in names)

    def values(self, name: str) -> np.ndarray:
        return self.derived[name].to_numpy(dtype=float)

    def budget(self, ax: Any) -> int:
        """At most one min/max pair per pixel column of the axes: more is invisible and only costs drawing time."""
        pixels = ax.get_position().width * ax.figure.get_figwidth() * ax.figure.dpi
        return max(2, min(self.max_points, 2 * math.ceil(pixels)))

    def plot(self, ax: Any, y_si: np.ndarray, si: str, unit: str, label: str, style: Mapping[str, Any]) -> None:
        t, y = envelope(self.t, y_si, self.budget(ax))
        ax.plot(t, y * _factor(si, unit), label=label, **style)


@dataclass(frozen=True)
class _EnvelopeSeries:
    """A series of an envelope file by name; ``a - b`` names the difference series the streaming run stored."""

    name: str

    def __sub__(self, other: _EnvelopeSeries) -> _EnvelopeSeries:
        from pipeline.report.envelopes import difference_name

        return _EnvelopeSeries(difference_name(self.name, other.name))


class _EnvelopeTrace(_Trace):
    """:class:`_Trace` over ``envelopes.parquet`` (:class:`pipeline.report.envelopes.Envelopes`): the same
    figures, drawn from the stored per-bin minima and maxima instead of every sample."""

    def __init__(self, envelopes: Any, max_points: int) -> None:
        self.envelopes = envelopes
        self.max_points = max_points
        self.t = np.array([envelopes.t_first, envelopes.t_last])  # first / last sample time (figure marks)

    @property
    def columns(self) -> list[str]:
        return self.envelopes.columns

    def has(self, *names: str) -> bool:
        return all(n in self.envelopes.series for n in names)

    def values(self, name: str) -> Any:
        return _EnvelopeSeries(name)

    def plot(self, ax: Any, y_si: Any, si: str, unit: str, label: str, style: Mapping[str, Any]) -> None:
        t, y = self.envelopes.points(y_si.name, self.budget(ax))
        ax.plot(t, y * _factor(si, unit), label=label, **style)


def make_trace(data: Any, max_points: int) -> _Trace:
    """The trace source of :func:`load_plot_data`'s result: a derived DataFrame or an envelope file."""
    return _Trace(data, max_points) if isinstance(data, pd.DataFrame) else _EnvelopeTrace(data, max_points)


def _legend(ax: Any, **kw: Any) -> None:
    ax.legend(fontsize=7, loc=kw.pop("loc", "upper right"), framealpha=0.8, **kw)


def _time_label(ax: Any) -> None:
    ax.set_xlabel("time [s]", fontsize=8)


def _valve_spans(ax: Any, tr: _Trace, name: str, color: str, label: str) -> bool:
    """Shade where the valve command ``name`` is open (> 0.5; full-resolution edges); True if any."""
    if not tr.has(name) or isinstance(tr, _EnvelopeTrace):  # valve shading: Ch. II kinds, which never stream
        return False
    is_open = tr.values(name) > 0.5
    if not is_open.any():
        return False
    edges = np.flatnonzero(np.diff(np.concatenate([[False], is_open, [False]]).astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2] - 1
    t = tr.t
    spans = [(t[s], max(t[e] - t[s], 0.0)) for s, e in zip(starts, ends)]  # one tuple per opening
    ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), facecolor=color, alpha=0.15,
                   label=label)
    return True
