"""Writers of the emulator's native log files (MCAP and CSV) and file helpers.

The layout is documented in ``datasets/README.md`` (MCAP layout version 2 by
default, version 1 still read and written on request; ``docs/LOGFORMAT.md``);
``derived.write_derived_mcap`` writes a run's ``derived.mcap``.  ``read_mcap_native`` and
``read_csv_native`` read back exactly that layout (round-trip tests, tools);
general input files go through the ingest stage.
"""

from pipeline.logformat.atomic import atomic_output, file_sha256, write_json_atomic
from pipeline.logformat.csv_native import read_csv_native, write_csv
from pipeline.logformat.layout import COMPACT_DECIMALS, FORMAT_VERSION, channel_table_markdown
from pipeline.logformat.mcap_native import DEFAULT_CHUNK_SIZE, read_mcap_native, write_mcap

__all__ = [
    "COMPACT_DECIMALS",
    "DEFAULT_CHUNK_SIZE",
    "FORMAT_VERSION",
    "atomic_output",
    "channel_table_markdown",
    "file_sha256",
    "read_csv_native",
    "read_mcap_native",
    "write_csv",
    "write_json_atomic",
    "write_mcap",
]
