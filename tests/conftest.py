"""Shared test fixtures: unique cell names, free loopback endpoints, real Zenoh sessions."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from hypothesis import HealthCheck, settings

from common.bus import zenoh_config
from common.config import ConfigError, load
from common.procs import free_port

# A property test fails on its property, never on how long an example took on a loaded machine
# (hypothesis' default 200 ms deadline and its too_slow check are timing floors: benchmarks measure time).
settings.register_profile("hrc", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("hrc")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def refusal(path: Path, text: str, kind: type) -> str:
    """Write ``text`` to ``path`` and load it as ``kind``: the ConfigError's message (it must refuse),
    checked to name the file."""
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load(path, kind)
    assert str(path) in str(err.value), str(err.value)
    return str(err.value)


@pytest.fixture
def cell() -> str:
    """A cell name no other test uses, so concurrent tests never cross-talk."""
    return "t" + uuid.uuid4().hex[:10]


@pytest.fixture
def zenoh_endpoint() -> str:
    """A fresh TCP loopback endpoint for a Zenoh listener."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def zenoh_hub(zenoh_endpoint: str) -> Iterator[zenoh.Session]:
    """A peer session listening on ``zenoh_endpoint``; other sessions and processes connect to it."""
    session = zenoh.open(zenoh_config(listen=[zenoh_endpoint]))
    try:
        yield session
    finally:
        session.close()


@pytest.fixture
def zenoh_client(zenoh_hub: zenoh.Session, zenoh_endpoint: str) -> Iterator[zenoh.Session]:
    """A second session connected to the hub."""
    session = zenoh.open(zenoh_config(connect=[zenoh_endpoint]))
    try:
        yield session
    finally:
        session.close()
