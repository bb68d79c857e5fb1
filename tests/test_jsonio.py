"""The one JSON-file reader (``sumo_net.jsonio.read_json``): every failure a one-line error naming the file."""

from __future__ import annotations

import pytest

from sumo_net.errors import JunctionError
from sumo_net.jsonio import read_json


class Refused(JunctionError, ValueError):
    pass


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no such file"),
        (b'{"a": ', "malformed JSON"),
        (b"\xff\xfe{}", "malformed JSON \\(not UTF-8"),
        (b"[1, 2]", "expected a JSON object, got list"),
        (b"[" * 100_000 + b"]" * 100_000, "malformed JSON"),  # nesting beyond the parser's recursion limit
    ],
)
def test_each_failure_names_the_file(tmp_path, content, message):
    path = tmp_path / "x.json"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(Refused, match=message) as info:
        read_json(path, Refused)
    assert str(info.value).startswith(str(path))


def test_a_directory_a_custom_missing_message_and_any_value(tmp_path):
    with pytest.raises(Refused, match="is a directory"):
        read_json(tmp_path, Refused)
    with pytest.raises(Refused, match=r"^run it first$"):
        read_json(tmp_path / "none.json", Refused, missing="run it first")
    (tmp_path / "l.json").write_text("[1, 2]")
    assert read_json(tmp_path / "l.json", Refused, object_only=False) == [1, 2]
    (tmp_path / "d.json").write_text('{"k": [1.5, null]}')
    assert read_json(tmp_path / "d.json", Refused) == {"k": [1.5, None]}
