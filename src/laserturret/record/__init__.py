"""Recording, live view and reading back: MCAP files and the Foxglove WebSocket protocol.

The daemon makes one sink (:class:`McapRecorder`, :class:`LiveServer`, or a
:class:`FanOut` of both), logs what :mod:`laserturret.record.channels` builds on every
tick, and closes it at shutdown. :func:`open_recording` reads a file back.
"""

from laserturret.record.live import LiveServer
from laserturret.record.reader import RecordedMessage, Recording, open_recording
from laserturret.record.recorder import McapRecorder, run_file_name
from laserturret.record.sink import FanOut, RecordSink, SinkStats, SinkStatus

__all__ = [
    "FanOut",
    "LiveServer",
    "McapRecorder",
    "RecordSink",
    "RecordedMessage",
    "Recording",
    "SinkStats",
    "SinkStatus",
    "open_recording",
    "run_file_name",
]
