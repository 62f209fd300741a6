"""A bad config file is refused at start with the file, the field path and the reason."""

from pathlib import Path
from typing import Annotated

import msgspec
import pytest

from common.config import ConfigError, load
from tests.conftest import refusal


class Inner(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    h: Annotated[float, msgspec.Meta(gt=0)] = 0.01


class Sample(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    rate_hz: Annotated[float, msgspec.Meta(gt=0, le=10000)] = 250.0
    walls: Inner = Inner()


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_defaults_without_a_file() -> None:
    assert load(None, Sample) == Sample()


def test_good_file(tmp_path: Path) -> None:
    assert load(write(tmp_path, "walls: {h: 0.5}\n"), Sample).walls.h == 0.5


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("walls: {h: -1}\n", "$.walls.h"),
        ("walls: {hh: 1}\n", "hh"),
        ("rate_hz: fast\n", "$.rate_hz"),
        ("rate_hz: .nan\n", "$.rate_hz"),
        ("walls: {h: .inf}\n", "$.walls.h"),
        ("- 1\n- 2\n", "mapping"),
        ("rate_hz: [1\n", "YAML"),
    ],
)
def test_bad_files_are_refused_with_path_and_reason(tmp_path: Path, text: str, fragment: str) -> None:
    assert fragment in refusal(tmp_path / "c.yaml", text, Sample)


def test_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load(tmp_path / "nope.yaml", Sample)


def test_a_file_that_is_not_utf8_is_refused_not_a_traceback(tmp_path: Path) -> None:
    p = tmp_path / "latin1.yaml"
    p.write_bytes("rate_hz: 5  # Stra\xdfe\n".encode("latin-1"))
    with pytest.raises(ConfigError, match=r"not UTF-8 text \(byte 18\)") as err:
        load(p, Sample)
    assert str(p) in str(err.value)


def test_an_alias_that_contains_itself_is_refused_not_a_traceback(tmp_path: Path) -> None:
    p = write(tmp_path, "walls: &w [*w]\n")
    with pytest.raises(ConfigError, match="alias that contains itself") as err:
        load(p, Sample)
    assert str(p) in str(err.value)
