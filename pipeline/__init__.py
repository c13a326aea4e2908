"""Actuator-rig logs to validation reports.

Stages (one sub-package each, data flows one way):
``ingest`` -> ``condition`` -> ``observe`` / ``replay`` -> ``report``.
``physics`` holds the dissertation's models as pure functions, ``control`` the
controllers, ``emulate`` the rig emulator that writes logs in the canonical
format (``logformat``).

Notebook API (:mod:`pipeline.api`, imported on first use so that ``import pipeline`` stays cheap)::

    log = pipeline.open(path)   # then log.condition(), .observe(), .replay(), .audit(), .plot()
"""

__version__ = "0.1.0"

_API = ("open", "example_path", "RigLog")


def __getattr__(name: str):
    # lazy: pipeline.api pulls in every stage (numba, scipy, matplotlib); `import pipeline` must not
    if name in _API:
        from pipeline import api

        return getattr(api, name)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
