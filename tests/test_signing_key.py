"""messages.signing_key: the one parser of the signing key, hex or file, for vehicle and ground."""

from __future__ import annotations

from pathlib import Path

import pytest

from messages.signing_key import (
    SIGNING_KEY_BYTES,
    SigningKeyError,
    parse_signing_key,
    signing_key_from_hex,
)

KEY = bytes(range(7, 7 + SIGNING_KEY_BYTES))


def test_64_hex_digits_are_the_key_in_either_case_and_with_whitespace() -> None:
    assert parse_signing_key(KEY.hex()) == KEY
    assert parse_signing_key(f"  {KEY.hex().upper()}\n") == KEY
    assert signing_key_from_hex(KEY.hex()) == KEY


def test_a_file_of_hex_digits_with_a_newline_is_read(tmp_path: Path) -> None:
    path = tmp_path / "key.txt"
    path.write_text(KEY.hex() + "\n")
    assert parse_signing_key(str(path)) == KEY


def test_a_file_of_32_raw_bytes_is_read_as_is(tmp_path: Path) -> None:
    raw = b"\n" + KEY[1:-1] + b" "  # raw bytes may look like whitespace: never stripped
    path = tmp_path / "key.bin"
    path.write_bytes(raw)
    assert parse_signing_key(str(path)) == raw


def test_hex_text_is_never_taken_for_a_file_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    other = bytes(SIGNING_KEY_BYTES)
    (tmp_path / KEY.hex()).write_bytes(other)
    assert parse_signing_key(KEY.hex()) == KEY


@pytest.mark.parametrize("text", ["", "   ", KEY.hex()[:-2], KEY.hex() + "00", "zz" * SIGNING_KEY_BYTES,
                                  "no/such/key/file", "nul\0byte"])
def test_neither_a_key_nor_a_readable_file_is_a_clear_error(text: str) -> None:
    with pytest.raises(SigningKeyError, match="signing key"):
        parse_signing_key(text)


@pytest.mark.parametrize("content", [b"", b"short", KEY.hex()[:-1].encode(), KEY + b"\x00", b"\xff" * 64])
def test_a_file_with_the_wrong_content_is_a_clear_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    with pytest.raises(SigningKeyError, match=f"{2 * SIGNING_KEY_BYTES} hex digits or {SIGNING_KEY_BYTES} raw"):
        parse_signing_key(str(path))


def test_a_directory_is_not_a_key_file(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="nor a readable file"):
        parse_signing_key(str(tmp_path))


@pytest.mark.parametrize("text", ["", KEY.hex()[:-1], "g" * 64])
def test_the_hex_only_form_reads_no_file(text: str) -> None:
    with pytest.raises(SigningKeyError, match="64 hex digits"):
        signing_key_from_hex(text)


@pytest.mark.parametrize("value", [None, 123, KEY])
def test_a_value_that_is_not_text_is_refused_not_crashed(value: object) -> None:
    for parse in (parse_signing_key, signing_key_from_hex):
        with pytest.raises(SigningKeyError, match="given as text"):
            parse(value)  # type: ignore[arg-type]


def test_a_mistyped_key_is_never_echoed_in_the_error() -> None:
    near_miss = KEY.hex()[:-1]
    for parse in (parse_signing_key, signing_key_from_hex):
        with pytest.raises(SigningKeyError) as err:
            parse(near_miss)
        assert near_miss not in str(err.value) and "63 hex digits" in str(err.value)


def test_the_error_is_a_value_error_for_callers_that_catch_those() -> None:
    assert issubclass(SigningKeyError, ValueError)


def test_a_scenario_checks_its_key_with_the_same_parser() -> None:
    from sitl.scenario import Scenario

    assert Scenario(signing_key_hex=KEY.hex()).validate().signing_key_hex == KEY.hex()
    with pytest.raises(ValueError, match="signing_key_hex: a signing key is 64 hex digits"):
        Scenario(signing_key_hex="00" * (SIGNING_KEY_BYTES - 1)).validate()


def test_the_scenario_checks_the_acoustic_fleet_key_too() -> None:
    from sitl.scenario import Scenario

    assert Scenario(acoustic_signing_key_hex=KEY.hex()).validate().acoustic_signing_key_hex == KEY.hex()
    with pytest.raises(ValueError, match="acoustic_signing_key_hex: a signing key is 64 hex digits"):
        Scenario(acoustic_signing_key_hex="zz" * SIGNING_KEY_BYTES).validate()
