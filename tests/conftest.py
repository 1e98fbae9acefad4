"""Shared fixtures: synthetic buildings from fixed seeds and the path to ../shared/data."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


def shared_folder(name: str) -> Path:
    """A folder of ../shared/data, or skip the test with a message naming it."""
    folder = SHARED_DATA / name
    if not folder.is_dir():
        pytest.skip(f"real data folder {folder} is absent (it lives beside the project, not in it)")
    return folder
