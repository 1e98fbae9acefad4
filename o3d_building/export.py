"""Stage 8, export: a reconstructed model as CityJSON 2.0 (a Building with an LoD-2 Solid).

The model's merged planar polygons become the Solid's surfaces, with their holes, and carry
CityJSON semantics (RoofSurface, WallSurface, GroundSurface). Rings keep the model's
orientation, which is CityJSON's: outer rings counter-clockwise seen from outside the solid,
inner rings clockwise. Vertices are stored as integers with a ``transform`` (millimetres by
default) in the input's coordinate frame, so projected coordinates survive exactly to the scale.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .errors import MeshWriteError

__all__ = ["to_cityjson", "write_cityjson"]

_SEMANTICS = {"roof": "RoofSurface", "wall": "WallSurface", "ground": "GroundSurface"}


def to_cityjson(model, object_id: str = "building", epsg: int | None = None, scale: float = 0.001,
                attributes: dict | None = None) -> dict:
    """A CityJSON 2.0 document holding one Building.

    Parameters
    ----------
    model : ReconstructionResult or list of Polygon
        ``reconstruct(..., return_result=True)``'s result (its ``polygons``, in the input's
        frame) or the polygons themselves.
    object_id : str
        Key of the Building in ``CityObjects``.
    epsg : int, optional
        EPSG code of the input's coordinate reference system (e.g. 7415 for RD New + NAP,
        3301 for the Estonian grid); written to ``metadata.referenceSystem``.
    scale : float
        Vertex quantum (metres). Vertices closer than this merge.
    attributes : dict, optional
        Extra Building attributes (JSON-serialisable).

    Returns
    -------
    dict
        Ready for ``json.dump``; valid against the CityJSON 2.0.2 schema.

    Raises
    ------
    ValueError
        When a polygon collapses below three vertices at this ``scale``, or no polygon is given.
    """
    polygons = list(getattr(model, "polygons", model))
    if not polygons:
        raise ValueError("the model has no polygons to export")
    rings = [[p.outer] + list(p.holes) for p in polygons]
    all_points = np.concatenate([r for face in rings for r in face])
    translate = np.floor(all_points.min(axis=0) / scale) * scale
    quantised = np.round((all_points - translate) / scale).astype(np.int64)
    unique, index = np.unique(quantised, axis=0, return_inverse=True)
    index = index.reshape(-1)

    surfaces, values, cursor = [], [], 0
    for polygon, face in zip(polygons, rings):
        surface = []
        for ring_number, ring in enumerate(face):
            ids = index[cursor:cursor + len(ring)]
            cursor += len(ring)
            # Vertices that merge at this scale leave repeated ids; a ring must not repeat one.
            keep = ids != np.roll(ids, 1)
            ids = ids[keep] if keep.any() else ids[:1]
            if len(ids) < 3:
                if ring_number == 0:
                    raise ValueError(f"a {polygon.label} polygon collapses below three vertices at scale {scale} m")
                continue
            surface.append(ids.tolist())
        surfaces.append(surface)
        values.append(list(_SEMANTICS).index(polygon.label))

    semantics = {"surfaces": [{"type": t} for t in _SEMANTICS.values()], "values": [values]}
    shares = np.asarray(getattr(model, "predicted_share", np.zeros(0)), dtype=float)
    if getattr(model, "n_predicted", 0) and len(shares) == len(polygons):
        # With a completion, one semantic surface a face, each saying how much of its support
        # was predicted rather than observed (CityJSON semantic objects take extra attributes).
        semantics = {"surfaces": [{"type": _SEMANTICS[p.label], "o3d_building_predicted_share": round(float(x), 3)}
                                  for p, x in zip(polygons, shares)],
                     "values": [list(range(len(polygons)))]}
    geometry = {
        "type": "Solid",
        "lod": "2.2",
        "boundaries": [surfaces],
        "semantics": semantics,
    }
    lo = (unique.min(axis=0) * scale + translate).tolist()
    hi = (unique.max(axis=0) * scale + translate).tolist()
    building = {"type": "Building", "geographicalExtent": lo + hi, "geometry": [geometry]}
    extra = dict(attributes or {})
    if hasattr(model, "volume"):
        extra.setdefault("o3d_building_volume_m3", round(float(model.volume), 3))
    if getattr(model, "n_predicted", 0):
        extra.setdefault("o3d_building_predicted_faces", int(model.predicted_faces))
    if getattr(model, "flags", None):
        extra.setdefault("o3d_building_flags", list(model.flags))
    roof = getattr(model, "roof", None)
    if roof is not None and roof.lacks_roof:
        extra.setdefault("o3d_building_roof_inferred", roof.from_walls or "none")
    if extra:
        building["attributes"] = extra
    metadata = {"geographicalExtent": lo + hi}
    if epsg is not None:
        metadata["referenceSystem"] = f"https://www.opengis.net/def/crs/EPSG/0/{int(epsg)}"
    return {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [scale] * 3, "translate": translate.tolist()},
        "metadata": metadata,
        "CityObjects": {object_id: building},
        "vertices": unique.tolist(),
    }


def write_cityjson(model, path, **kwargs) -> Path:
    """Write `to_cityjson` (same keywords) to ``path`` (``.json``, conventionally ``.city.json``)."""
    path = Path(os.fspath(path))
    document = to_cityjson(model, **kwargs)
    try:
        path.write_text(json.dumps(document, separators=(",", ":")) + "\n", encoding="utf-8")
    except OSError as exc:
        raise MeshWriteError(f"{path}: {exc}") from exc
    return path
