"""Actuator-rig logs to validation reports.

Stages (one sub-package each, data flows one way):
``ingest`` -> ``condition`` -> ``observe`` / ``replay`` -> ``report``.
``physics`` holds the dissertation's models as pure functions, ``control`` the
controllers, ``emulate`` the rig emulator that writes logs in the canonical
format (``logformat``).
"""

__version__ = "0.1.0"
