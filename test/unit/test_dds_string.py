"""dds.string_data: the serialized std_msgs/String's ``data`` as cyclonedds' own deserializer gives it."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("cyclonedds")

from taskupdate_ros.transport.dds import string_data  # noqa: E402
from taskupdate_ros.transport.std_msgs_string import String_  # noqa: E402


def _library(blob: bytes):
    try:
        return "ok", String_.deserialize(blob).data
    except Exception as exc:
        return "error", type(exc)


def _fast(blob: bytes):
    try:
        return "ok", string_data(blob)
    except Exception as exc:
        return "error", type(exc)


@given(st.text(max_size=300))
def test_a_serialized_string_decodes_as_the_library_does(text):
    blob = String_(data=text).serialize()
    assert string_data(blob) == text == String_.deserialize(blob).data


def _big_endian(raw: bytes) -> bytes:
    return b"\x00\x00\x00\x00" + (len(raw) + 1).to_bytes(4, "big") + raw + b"\x00"


@pytest.mark.parametrize("blob", [
    _big_endian("grüße {\"dst\":\"robot1\"}".encode()),  # a big-endian writer
    b"\x00\x01\x00\x00\x03\x00\x00\x00h\xff\x00",  # not UTF-8: UnicodeDecodeError in both
    b"\x00\x01\x00\x00\x03\x00\x00\x00hi",  # the length past the end: the library's own error
    b"\x00\x01\x00\x00\x03\x00\x00\x00hix",  # no NUL at the end: the library drops the last byte anyway
    b"\x00\x01\x00\x00\x00\x00\x00\x00",  # length 0
    b"\x00\x01\x00\x00\x01\x00\x00\x00\x00",  # the empty string
    b"\x00\x01\x00",  # shorter than a header
])
def test_odd_and_bad_samples_give_what_the_library_gives(blob):
    assert _fast(blob) == _library(blob)


@given(st.binary(max_size=40))
def test_any_bytes_after_a_little_endian_header_give_what_the_library_gives(tail):
    blob = b"\x00\x01\x00\x00" + tail
    assert _fast(blob) == _library(blob)
