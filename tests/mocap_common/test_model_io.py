"""Versioned ``.npz`` bundles: what is refused, and how."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocap_common.model_io import load_bundle, save_bundle


def _bundle(path: Path) -> Path:
    return save_bundle(path, fmt="demo", version=1, meta={"a": 1}, arrays={"x": np.arange(3.0)})


def test_round_trip(tmp_path: Path) -> None:
    meta, arrays = load_bundle(_bundle(tmp_path / "m.npz"), fmt="demo", version=1)
    assert meta["a"] == 1
    np.testing.assert_array_equal(arrays["x"], np.arange(3.0))


@pytest.mark.parametrize("cut", [0.5, 0.9])
def test_a_truncated_file_is_a_value_error_naming_it(tmp_path: Path, cut: float) -> None:
    path = _bundle(tmp_path / "m.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(ValueError, match=r"m\.npz"):
        load_bundle(path, fmt="demo", version=1)


def test_another_format_or_version_is_refused(tmp_path: Path) -> None:
    path = _bundle(tmp_path / "m.npz")
    with pytest.raises(ValueError, match="expected a other bundle"):
        load_bundle(path, fmt="other", version=1)
    with pytest.raises(ValueError, match="version 2"):
        load_bundle(path, fmt="demo", version=2)
