""".mat (scipy.io.savemat, h5py), TDMS (npTDMS TdmsWriter) and MDF 4 (asammdf) files written by their own libraries."""

from __future__ import annotations

from pathlib import Path

import numpy as np

N = 200
T = np.arange(N) * 1e-3


def mat_v5(path: Path, compress: bool = True) -> Path:
    import scipy.io

    structure_with_time = {
        "time": T[:, None],
        "signals": [
            {"values": np.c_[0.05 + 0.01 * np.sin(T), 3e5 + 1e3 * T], "label": "state", "blockName": "rig/To Workspace"},
            {"values": (2e5 + T)[:, None], "label": "", "blockName": "rig/pb"},
        ],
    }
    scipy.io.savemat(path, {
        "t": T, "x_mm": 50 + 10 * np.sin(T), "P": np.c_[3e5 + T, 2e5 + T],
        "sim": structure_with_time,
        "ts_supply": {"Time": T, "Data": 600 + T, "DataInfo": {"Units": "kPa"}},
    }, do_compression=compress)
    return path


_MAT73_HEADER = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Dec 17 00:00:00 2026 HDF5 schema 1.00 ."
                 .ljust(116) + bytes(8) + b"\x00\x02IM")


def mat_v73(path: Path) -> Path:
    """A v7.3 file the way MATLAB lays it out: 512-byte user block, column-major arrays, MATLAB_class attributes."""
    import h5py

    def put(parent, name, values, cls="double"):
        ds = parent.create_dataset(name, data=np.atleast_2d(values))
        ds.attrs["MATLAB_class"] = np.bytes_(cls)

    with h5py.File(path, "w", userblock_size=512) as f:
        put(f, "t", T)
        put(f, "pa", 3e5 + T)
        g = f.create_group("logsout")
        g.attrs["MATLAB_class"] = np.bytes_("struct")
        put(g, "time", T)
        put(g, "x", 0.05 + 0.01 * np.sin(T))
        opaque = f.create_dataset("ts", data=np.zeros((1, 6), np.uint32))
        opaque.attrs["MATLAB_class"] = np.bytes_("timeseries")
        opaque.attrs["MATLAB_object_decode"] = np.int32(3)
    with open(path, "r+b") as stream:
        stream.write(_MAT73_HEADER)
    return path


def tdms(path: Path) -> Path:
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    with TdmsWriter(path) as w:
        w.write_segment([
            RootObject({"name": "run 1"}), GroupObject("DAQ"),
            ChannelObject("DAQ", "pa", 3e5 + T, properties={
                "unit_string": "Pa", "wf_increment": 1e-3, "wf_start_offset": 0.0,
                "wf_start_time": np.datetime64("2026-01-01T00:00:00")}),
            ChannelObject("DAQ", "pot", 5.0 + np.sin(T), properties={
                "unit_string": "V", "wf_increment": 1e-3, "wf_start_offset": 0.0,
                "wf_start_time": np.datetime64("2026-01-01T00:00:00")}),
            ChannelObject("Slow", "Time", T[::10]),
            ChannelObject("Slow", "x", 50 + np.sin(T[::10]), properties={"unit_string": "mm"}),
        ])
        # a second segment appends to the waveform channels
        w.write_segment([ChannelObject("DAQ", "pa", 3e5 + T[-1] + 1e-3 * np.arange(1, 11))])
    return path


def mdf(path: Path, compression: int = 0) -> Path:
    from asammdf import MDF, Signal

    m = MDF(version="4.10")
    m.append([Signal(3e5 + T, T, name="pa", unit="Pa"), Signal(50 + np.sin(T), T, name="x", unit="mm")])
    slow = T[::10]
    m.append([Signal(np.arange(slow.size, dtype=np.int16), slow, name="pb_counts", unit="",
                     conversion={"a": 100.0, "b": 2e5}),  # linear conversion in the file: 100 Pa per count
              Signal(np.arange(slow.size) % 2, slow, name="inlet", unit="")])
    m.save(path, overwrite=True, compression=compression)
    return path
