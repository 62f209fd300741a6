"""The recorder service: every message of a cell into MCAP files that open in Foxglove.

The files themselves are the recording library's (recording/: the writer, readers, salvage, the
3D scene, the schemas), which this service and the tools share. This package is the service:
``RecorderConfig`` (its configuration: the library's FileSettings and its own; README.md), its
Zenoh shell (shell.py) and its ``__main__`` (``python -m services.recorder``, also ``salvage``).
"""

from services.recorder.config import RecorderConfig

__all__ = ["RecorderConfig"]
