"""MATLAB ``.mat`` files: v4/v5/v7 with ``scipy.io.loadmat``, v7.3 (HDF5) with h5py.

scipy reads the classic format completely (compressed v7 included); v7.3 is
HDF5 underneath and h5py is the HDF5 binding (MATLAB stores arrays
column-major, so h5py's shapes are transposed back here; structs are HDF5
groups, struct arrays and cells are object references, resolved here).

What is a source (``variable`` or ``struct.field`` paths, 1-based columns as
MATLAB counts them, ``y.2`` = ``y(:,2)``):

- **plain arrays with a time vector**: numeric vectors (or N x k matrices,
  one source per column) as long as the time vector: the rig config's
  ``[time] source`` (a variable or struct path), else a variable named
  ``t``, ``time``, ``tout``, ... (same level of the struct tree);
- **Simulink "Structure with time"** (``To Workspace`` / logging / ``sim``
  output: a struct with ``time`` and ``signals`` [struct array with
  ``values``, ``label``, ``blockName``]): ``var.<label>`` (or
  ``var.signals<k>`` when unlabelled; ``.1`` ... for wide signals) on ``var.time``;
- **timeseries-like structs**: a struct with fields ``Time`` and ``Data``
  (what ``struct(ts)``-style exports and ``get(ts)`` give; units from
  ``DataInfo.Units`` or ``Units`` when present): ``var`` (``var.<k>`` for
  matrix data).  A struct of such structs is a ``Dataset`` export: ``ds.<name>``.

**Not readable without MATLAB**: ``timeseries``, ``timetable``,
``Simulink.SimulationData.Dataset`` and other class objects saved as such are
MATLAB Class Object System (MCOS) blobs whose layout MATLAB does not publish;
scipy and h5py see only an opaque handle.  Such a variable is reported by
name with how to export it (``ts.Time`` / ``ts.Data`` in a struct, or the
"Structure with time" format), and the file is an error only when nothing
else in it is readable.  Units: ``.mat`` arrays carry none, so the rig config
gives them (timeseries ``Units`` excepted).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest.errors import IngestError
from pipeline.ingest.table_raw import TIME_NAMES, ArraySource, raw_from_sources

__all__ = ["HDF5_MAGIC", "MatError", "is_mat_v5", "read_mat"]

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_OPAQUE = "<opaque MATLAB object>"


class MatError(IngestError):
    """A .mat file that cannot be read."""


def is_mat_v5(head: bytes) -> bool:
    return head[:10] == b"MATLAB 5.0" or head[:10] == b"MATLAB 7.3"


# ------------------------------------------------------------------ loading


def _load_v5(target: Path) -> dict[str, Any]:
    import scipy.io

    try:
        data = scipy.io.loadmat(target, simplify_cells=True, mat_dtype=False)
    except Exception as exc:  # NotImplementedError is scipy's word for v7.3; an HDF5 body is v7.3 whatever it says
        import h5py

        if isinstance(exc, NotImplementedError) or h5py.is_hdf5(target):
            raise _V73() from exc
        raise
    return {k: _v5_node(v) for k, v in data.items() if not k.startswith("__")}


class _V73(Exception):
    pass


def _v5_node(value: Any) -> Any:
    import scipy.io.matlab as mio

    if isinstance(value, dict):
        return {k: _v5_node(v) for k, v in value.items()}
    if isinstance(value, mio.MatlabOpaque) or (isinstance(value, np.ndarray) and value.dtype.names and "s0" in value.dtype.names):
        return _OPAQUE
    if isinstance(value, np.ndarray) and value.dtype == object:
        return [_v5_node(v) for v in value.reshape(-1)]
    if isinstance(value, list):
        return [_v5_node(v) for v in value]
    return value


def _load_v73(target: Path) -> dict[str, Any]:
    import h5py

    with h5py.File(target, "r") as f:
        return {k: _h5_node(f, f[k]) for k in f.keys() if not k.startswith("#")}


def _h5_node(f, obj) -> Any:
    import h5py

    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if "MATLAB_object_decode" in obj.attrs or cls in ("timeseries", "timetable", "table", "string", "datetime") \
            or cls.startswith("Simulink"):
        return _OPAQUE
    if isinstance(obj, h5py.Group):
        return {k: _h5_node(f, obj[k]) for k in obj.keys()}
    if obj.dtype == h5py.ref_dtype or obj.dtype.kind == "O":
        refs = obj[()].T.reshape(-1)
        items = [_h5_node(f, f[r]) for r in refs]
        return items if len(items) != 1 else items[0]
    if "MATLAB_empty" in obj.attrs:
        return np.empty(0)
    data = obj[()]
    if cls == "char":
        return "".join(chr(c) for c in np.asarray(data).T.reshape(-1))
    arr = np.asarray(data)
    return arr.T if arr.ndim == 2 else arr


def _struct_array(value: Any) -> list[dict]:
    """A struct array as a list of dicts (scipy gives a list; h5py a dict of lists)."""
    if isinstance(value, dict):
        lists = {k: v for k, v in value.items() if isinstance(v, list)}
        if lists and len(lists) == len(value):
            n = len(next(iter(lists.values())))
            return [{k: v[i] for k, v in value.items()} for i in range(n)]
        return [value]
    if isinstance(value, list):
        return [v for v in value if isinstance(v, dict)]
    return []


# ------------------------------------------------------------------ sources


def _columns(name: str, values: np.ndarray, n: int) -> list[tuple[str, np.ndarray]]:
    arr = np.asarray(values)
    if arr.dtype.kind not in "fiub" or arr.size == 0:
        return []
    if arr.ndim <= 1 or 1 in arr.shape:
        flat = arr.reshape(-1)
        return [(name, flat)] if flat.size == n else []
    if arr.ndim == 2:
        if arr.shape[0] != n and arr.shape[1] == n:
            arr = arr.T
        if arr.shape[0] == n:
            return [(f"{name}.{k + 1}", arr[:, k]) for k in range(arr.shape[1])]
    return []


def _time_vector(node: dict, explicit: str | None) -> tuple[str, np.ndarray] | None:
    names = [explicit] if explicit else []
    names += [k for k in node if isinstance(k, str) and k.lower() in TIME_NAMES]
    for key in names:
        value = node.get(key)
        if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.size > 0 and (
                value.ndim <= 1 or value.size in value.shape):
            return key, value.reshape(-1).astype(float)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return key, np.array([float(value)])
    return None


def _walk(node: dict, prefix: str, explicit: str | None, out: list[ArraySource], notes: list[str], depth: int = 0):
    if depth > 8:
        return
    lower = {k.lower(): k for k in node}
    if "time" in lower and "signals" in lower:  # Simulink "Structure with time"
        _structure_with_time(node, prefix.rstrip("."), lower, out, notes)
        return
    if "time" in lower and "data" in lower:  # timeseries-like struct
        _timeseries(node, prefix.rstrip("."), lower, out)
        return
    local = explicit[len(prefix):] if explicit and explicit.startswith(prefix) and "." not in explicit[len(prefix):] else None
    found = _time_vector(node, local)
    for key, value in node.items():
        path = prefix + key
        if value is _OPAQUE or (isinstance(value, str) and value == _OPAQUE):
            notes.append(f"variable {path!r} is a MATLAB class object (timeseries / timetable / Dataset); "
                         "scipy and h5py cannot read those without MATLAB: save ts.Time and ts.Data in a struct, "
                         "or log in the 'Structure with time' format")
        elif isinstance(value, dict):
            _walk(value, path + ".", explicit, out, notes, depth + 1)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for k, item in enumerate(value):
                _walk(item, f"{path}{k + 1}.", explicit, out, notes, depth + 1)
        elif found is not None and key != found[0] and isinstance(value, np.ndarray):
            for name, col in _columns(path, value, found[1].size):
                out.append(ArraySource(name, found[1], col, None, prefix.rstrip(".") or path, name))


def _structure_with_time(node: dict, var: str, lower: dict, out: list[ArraySource], notes: list[str]) -> None:
    t = np.asarray(node[lower["time"]], dtype=float).reshape(-1)
    if t.size == 0:
        notes.append(f"{var}: 'Structure with time' has an empty time vector (saved as 'Structure'?); "
                     "give [time] source in the rig config")
        return
    for k, sig in enumerate(_struct_array(node[lower["signals"]])):
        label = sig.get("label")
        label = label if isinstance(label, str) and label.strip() else f"signals{k + 1}"
        values = sig.get("values")
        if isinstance(values, np.ndarray):
            values = values.reshape(t.size, -1) if values.size % max(t.size, 1) == 0 and values.ndim > 2 else values
            for name, col in _columns(f"{var}.{label.strip()}", values, t.size):
                out.append(ArraySource(name, t, col, None, var, name[len(var) + 1:]))


def _timeseries(node: dict, var: str, lower: dict, out: list[ArraySource]) -> None:
    t = np.asarray(node[lower["time"]], dtype=float).reshape(-1)
    unit = None
    info = node.get(lower.get("datainfo", ""), {})
    for candidate in (info.get("Units") if isinstance(info, dict) else None, node.get(lower.get("units", ""))):
        if isinstance(candidate, str) and candidate.strip():
            unit = candidate.strip()
    for name, col in _columns(var, node[lower["data"]], t.size):
        out.append(ArraySource(name, t, col, unit, var, None))


def read_mat(path: str | os.PathLike[str], config: Any = None):
    """Read a ``.mat`` file into a RawLog (see the module docstring)."""
    target = Path(path)
    explicit = getattr(getattr(config, "time", None), "source", None)
    notes: list[str] = []
    try:
        try:
            tree, version = _load_v5(target), "5"
        except _V73:
            tree, version = _load_v73(target), "7.3"
    except MatError:
        raise
    except Exception as exc:  # scipy: ValueError, TypeError, zlib.error, OSError; h5py: OSError, KeyError
        raise MatError(target, f"not a readable MATLAB file ({type(exc).__name__}: {str(exc)[:200]})") from exc
    sources: list[ArraySource] = []
    _walk(tree, "", explicit, sources, notes)
    scale = 1.0
    unit = getattr(getattr(config, "time", None), "unit", None)
    if unit:
        from pipeline.units import to_si

        scale = float(to_si(1.0, unit, expect="s"))
    if scale != 1.0:
        cache: dict[int, np.ndarray] = {}
        for s in sources:
            s.time = cache.setdefault(id(s.time), s.time * scale)
    if not sources:
        why = "; ".join(notes[:2]) or "no numeric array with a time vector (name it t/time/tout or give [time] source)"
        raise MatError(target, f"nothing readable: {why}")
    return raw_from_sources(target, sources, "mat", {"mat.version": version}, notes)
