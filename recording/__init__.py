"""The recording library: a cell's messages in MCAP files that open in Foxglove, written, read back
and repaired without Zenoh. Its users are the recorder service (services/recorder: config, shell,
``__main__``) and the tools (hrc info, replay, plot, foxglove, hrc up's salvage, the benchmarks);
both import only the names below (tests/test_tool_boundaries.py checks it).

- ``FileSettings``: where files go, how they rotate, how chunks are cut and compressed.
- ``RecordingWriter(settings, cell)``: the MCAP writer; ``write(key, payload, recv_ns)`` one sample as
  received, ``tick()`` closes a chunk when due, ``close()`` finishes the file; ``stats`` counts what
  was written, ``recording_summary(stats)`` says it as one JSON-able dict. ``Transcoder`` is its
  part without a file: a sample as the JSON a recording holds, with the derived Foxglove channels.
- ``SceneParams``, ``load_scene(path)``, ``scene_for(scene_from, config_path)``: the 3D scene's walls,
  payload and sensor mount, from a cell spec; ``PARAMETERS`` (its key suffix) and ``LOG_SCHEMA``:
  the foxglove.Log channel of live parameter changes.
- ``iter_messages(path)``: every (channel, schema, message) of a recording, a cut one up to its cut;
  ``scan(file, ScanResult())`` every whole record; ``NotMcapError`` for a file that is not one.
- ``salvage(src, dst)``, ``default_out(path)``, ``has_footer(path)``, ``salvage_unfinished(folder)``:
  find and repair files a killed recorder left.
"""

from recording.salvage import (
    NotMcapError,
    ScanResult,
    default_out,
    has_footer,
    iter_messages,
    salvage,
    salvage_unfinished,
    scan,
)
from recording.scene import LOG_SCHEMA, PARAMETERS, SceneParams, load_scene, scene_for
from recording.settings import Compression, FileSettings
from recording.writer import RecordingWriter, Transcoder, WriterStats, recording_summary

__all__ = [
    "LOG_SCHEMA",
    "PARAMETERS",
    "Compression",
    "FileSettings",
    "NotMcapError",
    "RecordingWriter",
    "ScanResult",
    "SceneParams",
    "Transcoder",
    "WriterStats",
    "default_out",
    "has_footer",
    "iter_messages",
    "load_scene",
    "recording_summary",
    "salvage",
    "salvage_unfinished",
    "scan",
    "scene_for",
]
