"""Meshcat replays of simulation results: standalone HTML files, or live playback.

* :func:`record_replay` writes one self-contained HTML file (meshcat's viewer inlined) in which
  the robot follows q(t) and a ghost follows q_ref(t); several results can share one replay.
  It needs no Meshcat server, no browser and no network.
* :func:`play_live` pushes the same scene to a Meshcat server (started for the purpose and
  shut down afterwards) for viewing in a browser.

``import fnftsm.replay`` does not import meshcat; the functions do, when called.
"""

from fnftsm.replay.live import LiveReplay, play_live
from fnftsm.replay.recorder import DEFAULT_HARD_MAX_BYTES, DEFAULT_MAX_BYTES, RecordingWindow, record_replay
from fnftsm.replay.scene import (
    DEFAULT_COLORS,
    REFERENCE_STYLES,
    ReplayGeometryWarning,
    ReplayScene,
    ReplaySizeWarning,
    ReplayWarning,
)

__all__ = [
    "DEFAULT_COLORS",
    "DEFAULT_HARD_MAX_BYTES",
    "DEFAULT_MAX_BYTES",
    "REFERENCE_STYLES",
    "LiveReplay",
    "RecordingWindow",
    "ReplayGeometryWarning",
    "ReplayScene",
    "ReplaySizeWarning",
    "ReplayWarning",
    "play_live",
    "record_replay",
]
