"""Where the public datasets are: $LIDARMAP_DATA, else ``shared/data`` beside the repository."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def data_dir() -> Path:
    env = os.environ.get("LIDARMAP_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def dataset(relative: str) -> Path:
    """The path of a dataset file, or skip the test saying where it was looked for."""
    path = data_dir() / relative
    if not path.is_file():
        pytest.skip(f"dataset {relative} not found under {data_dir()} (set LIDARMAP_DATA to the data directory)")
    return path
