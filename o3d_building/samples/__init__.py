"""Small sample buildings shipped with the package (no network needed).

Each sample is a scan of a synthetic building made by `o3d_building.synthetic` at a fixed seed
and saved as a float64 PLY beside this file; `index.json` records how. Regenerate them with
``python examples/make_samples.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["names", "load", "path", "truth", "info"]

_HERE = Path(__file__).resolve().parent


def _index() -> dict:
    with open(_HERE / "index.json", "r", encoding="utf-8") as handle:
        return json.load(handle)


def names() -> list[str]:
    """Names of the bundled samples."""
    return sorted(_index())


def info(name: str) -> dict:
    """How a sample was made: kind, seed, scan type, point count, noise (metres)."""
    index = _index()
    if name not in index:
        raise KeyError(f"no sample named {name!r}; choose one of {sorted(index)}")
    return dict(index[name])


def path(name: str) -> Path:
    """Path of a sample's PLY file."""
    return _HERE / info(name)["file"]


def load(name: str):
    """Load a sample as an ``o3d.geometry.PointCloud`` (metres, float64)."""
    from ..io.clouds import read_point_cloud

    return read_point_cloud(path(name))


def truth(name: str):
    """The sample's ground truth as a `synthetic.SyntheticBuilding` (regenerated, exact)."""
    from ..synthetic import make_building

    meta = info(name)
    return make_building(meta["kind"], seed=meta["seed"], offset=tuple(meta.get("offset", (0.0, 0.0, 0.0))))
