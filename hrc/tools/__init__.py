"""Tools that watch a cell or read its recordings, and change nothing of its motion: monitor, topic,
health, param, replay, info, plot, the live Foxglove view and layout. A tool never imports
hrc/cell or hrc/experiments, and reads recordings only through the recording library's public API."""
