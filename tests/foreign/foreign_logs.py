"""Foreign-shaped lab logs for the new-user tests, written with other libraries' own writers (pandas, csv, numpy).

:func:`write_new_user_log` is the log of issue 10: a headerless, tab-separated
CSV with CRLF line ends, 100 Hz with jitter and about 100 gaps, time in ms,
laser position in mm, pressure in bar gauge, a load-cell force in N, no valve
command.  0..40 s an outside drive moves the piston (chambers vented) through
the load cell: a friction test with known Stribeck friction; 41..90 s the piston
is held and chamber A, charged to 5 bar gauge, leaks down with a known time
constant.  Columns in the order t, force, position, pressure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.physics.params import load_rig
from pipeline.physics.rig_template import template_path

#: The truth the new-user log is built from (SI).
TRUTH = {"coulomb_friction": 12.0, "static_friction": 18.0, "stribeck_velocity": 0.01, "viscous_friction": 60.0,
         "leak_time_constant": 30.0, "leak_start_gauge": 5e5, "rate_hz": 100.0, "gaps": 100}
ATM = 101325.0


def _stribeck(v):
    t = TRUTH
    return ((t["coulomb_friction"] + (t["static_friction"] - t["coulomb_friction"])
             * np.exp(-(v / t["stribeck_velocity"]) ** 2)) * np.sign(v) + t["viscous_friction"] * v)


def new_user_samples(seed: int = 10) -> pd.DataFrame:
    """The samples (SI, before the file's units) of the new-user log."""
    rng = np.random.default_rng(seed)
    rig = load_rig(template_path("pneumatic"))
    n = int(90.0 * TRUTH["rate_hz"])
    t = np.arange(n) / TRUTH["rate_hz"] + rng.uniform(-0.3e-3, 0.3e-3, n)  # +-0.3 ms jitter
    # friction test: two sines under a 2 s taper at both ends of 0..40 s, then held at 100 mm
    w = np.clip(np.minimum(t, 40.0 - t) / 2.0, 0.0, 1.0) ** 2
    w = np.where(t < 40.0, w, 0.0)
    s = 0.05 * np.sin(2 * np.pi * 0.25 * t) + 0.01 * np.sin(2 * np.pi * 1.1 * t)
    ds = 0.05 * 2 * np.pi * 0.25 * np.cos(2 * np.pi * 0.25 * t) + 0.01 * 2 * np.pi * 1.1 * np.cos(2 * np.pi * 1.1 * t)
    dds = -(0.05 * (2 * np.pi * 0.25) ** 2 * np.sin(2 * np.pi * 0.25 * t)
            + 0.01 * (2 * np.pi * 1.1) ** 2 * np.sin(2 * np.pi * 1.1 * t))
    dw = np.where((t > 0) & (t < 40.0), np.where(t < 20.0, 2 * np.clip(t / 2, 0, 1) / 2 * (t < 2),
                                                 -2 * np.clip((40 - t) / 2, 0, 1) / 2 * (t > 38)), 0.0)
    ddw = np.where((t > 0) & (t < 2), 0.5, 0.0) + np.where((t > 38) & (t < 40), 0.5, 0.0)
    x = 0.1 + w * s
    v = w * ds + dw * s
    a = w * dds + 2 * dw * ds + ddw * s
    pa = np.where(t < 41.0, ATM, ATM + TRUTH["leak_start_gauge"] * np.exp(-(t - 41.0) / TRUTH["leak_time_constant"]))
    pa = pa + rng.normal(0.0, 200.0, n)
    f_pneu = (pa - ATM) * rig.cylinder.area_a  # chamber B vented
    force = np.where(t < 40.0, rig.load.mass * a + _stribeck(v) - f_pneu, -f_pneu) + rng.normal(0.0, 0.3, n)
    x = x + rng.normal(0.0, 5e-6, n)  # laser: 5 um noise
    frame = pd.DataFrame({"t": t, "force": force, "x": x, "p": pa})
    # ~100 gaps of 1..4 missing samples
    drop = np.unique(np.concatenate([np.arange(k, k + rng.integers(1, 5))
                                     for k in rng.choice(np.arange(50, n - 50), TRUTH["gaps"], replace=False)]))
    return frame.drop(index=drop).reset_index(drop=True)


def write_new_user_log(path: Path, seed: int = 10) -> Path:
    """The headerless tab CSV with CRLF (module docstring), written by pandas."""
    f = new_user_samples(seed)
    out = pd.DataFrame({"t_ms": f["t"] * 1e3, "force_N": f["force"], "x_mm": f["x"] * 1e3,
                        "p_bar_gauge": (f["p"] - ATM) / 1e5})
    out.to_csv(path, sep="\t", header=False, index=False, lineterminator="\r\n", float_format="%.4f")
    return path
