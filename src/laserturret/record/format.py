"""What makes a file a laserturret recording: the MCAP magic and our metadata record.

A recording is an MCAP file (https://mcap.dev/spec) whose metadata record
:data:`METADATA_NAME` holds string keys: ``format_version`` (:data:`FORMAT_VERSION`,
checked by the reader), ``software_version`` (``laserturret.__version__``),
``started_utc`` (ISO 8601, for people) and whatever the caller adds, by convention
``config`` (the resolved configuration as JSON). Message times are the daemon's
``stamp_ns`` (``time.monotonic_ns()``), unchanged, so a viewer shows them as seconds
after 1970-01-01 plus the machine's uptime.
"""

from __future__ import annotations

#: Bumped whenever a topic, a field or its meaning changes incompatibly.
FORMAT_VERSION = "1"

#: Name of the MCAP metadata record laserturret writes once, at the start.
METADATA_NAME = "laserturret"

#: The MCAP magic, at both ends of a complete file (spec: "Magic").
MCAP_MAGIC = b"\x89MCAP0\r\n"
