"""The bounded JSON decoder: depth counted outside strings, strict numbers, typed refusals."""

from __future__ import annotations

import json

import pytest

from service.json_body import MAX_JSON_DEPTH, json_depth, loads_bounded, value_depth


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        (b"1", 0),
        (b"[]", 1),
        (b'{"a": [1, {"b": []}]}', 4),
        (b'["[[[[", "\\"]]]", {"k": "{"}]', 2),  # brackets and escaped quotes inside strings
        (b"[" * 1000 + b"]" * 1000, 1000),
    ],
)
def test_depth_skips_strings(text: bytes, depth: int) -> None:
    assert json_depth(text) == depth


def test_deep_bodies_are_a_decode_error_not_a_recursion_error() -> None:
    for body in (b"[" * 1000 + b"]" * 1000, b'{"a":' * 1000 + b"1" + b"}" * 1000):
        with pytest.raises(json.JSONDecodeError, match="nested 1000 levels deep"):
            loads_bounded(body)
    depth_ok = b"[" * MAX_JSON_DEPTH + b"]" * MAX_JSON_DEPTH
    assert value_depth(loads_bounded(depth_ok)) == MAX_JSON_DEPTH


def test_constants_are_refused() -> None:
    with pytest.raises(ValueError, match="NaN is not a JSON number"):
        loads_bounded(b"[NaN]")


def test_value_depth_is_iterative() -> None:
    value: list[object] = []
    for _ in range(5000):
        value = [value]
    assert value_depth(value) == 5001
    assert value_depth({"a": [1, {"b": 2}]}) == 3 and value_depth(7) == 0
