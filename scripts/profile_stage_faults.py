"""Where a whole-log stage's CPU goes: ``run_log`` with the audit and tracking stages profiled (cProfile on
CPU time) and their user / system seconds and minor page faults printed (docs/LONG_LOGS.md, Item 1).

    python scripts/profile_stage_faults.py LOG OUT TAG

Run it on two lengths of the ``bench scaling`` logs, with and without fixed glibc thresholds
(``MALLOC_MMAP_THRESHOLD_=67108864 MALLOC_TRIM_THRESHOLD_=1073741824``), to separate page-fault (system)
time from the stages' own work.  A diagnostic, not a benchmark: it wraps two functions of
:mod:`pipeline.analyse` in this process only.
"""

from __future__ import annotations

import cProfile
import pstats
import resource
import sys
import time

import pipeline.analyse as analyse_module
from pipeline.run import run_log


def main(log: str, out: str, tag: str) -> None:
    profiles: dict[str, cProfile.Profile] = {}

    def wrap(name, fn):
        def inner(*args, **kwargs):
            prof = profiles.setdefault(name, cProfile.Profile(time.process_time))
            r0, c0 = resource.getrusage(resource.RUSAGE_SELF), time.process_time()
            prof.enable()
            try:
                return fn(*args, **kwargs)
            finally:
                prof.disable()
                r1 = resource.getrusage(resource.RUSAGE_SELF)
                print(f"{tag} {name}: cpu {time.process_time() - c0:.2f} s user {r1.ru_utime - r0.ru_utime:.2f} "
                      f"sys {r1.ru_stime - r0.ru_stime:.2f} minflt {r1.ru_minflt - r0.ru_minflt}", flush=True)
        return inner

    analyse_module.audit_observers = wrap("audit", analyse_module.audit_observers)
    analyse_module._track = wrap("track", analyse_module._track)
    result = run_log(log, out, report=False)
    print(tag, "cpu timings", result.summary["timings"]["cpu"])
    for name, prof in profiles.items():
        print(f"===== {tag} {name}")
        pstats.Stats(prof).sort_stats("tottime").print_stats(14)


if __name__ == "__main__":
    main(*sys.argv[1:4])
