"""Stage 8, export: a reconstructed model as CityJSON 2.0 (a Building with an LoD-2 Solid),
one file, or one line of a CityJSONSeq (``.city.jsonl``: a header, then one feature a line).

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

from ..errors import MeshWriteError

__all__ = ["to_cityjson", "write_cityjson", "model_status", "model_attributes", "building_object", "footprint_object", "block_geometry",
           "stepped_geometry",
           "cityjsonseq_header", "cityjson_feature", "write_cityjsonseq", "merge_features", "write_document",
           "model_translate"]

_SEMANTICS = {"roof": "RoofSurface", "wall": "WallSurface", "ground": "GroundSurface", "ceiling": "OuterCeilingSurface"}


def to_cityjson(model, object_id: str = "building", epsg: int | None = None, scale: float = 0.001,
                attributes: dict | None = None, timed: bool = True) -> dict:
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
        Extra Building attributes (JSON-serialisable). A result's own (`model_attributes`:
        RMS, points, faces, status, roof heights, ...) are always written.
    timed : bool
        Write the ``seconds`` attribute; False for files that are byte-identical run to run.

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
    translate = model_translate(polygons, scale)
    building, vertices = building_object(model, translate, scale, attributes, timed=timed)
    extent = building["geographicalExtent"]
    metadata = {"geographicalExtent": extent}
    if epsg is not None:
        metadata["referenceSystem"] = _crs(epsg)
    return {**_document(translate, scale, {object_id: building}, vertices), "metadata": metadata}


def model_translate(polygons, scale: float) -> np.ndarray:
    """(3,) the transform's translation for polygons: their lowest corner, floored to the scale
    (so that translations of several models differ by whole quanta)."""
    return np.floor(np.concatenate([r for p in polygons for r in [p.outer, *p.holes]]).min(axis=0) / scale) * scale


def _document(translate, scale: float, city_objects: dict, vertices: list) -> dict:
    """A CityJSON 2.0 object with its transform, objects and vertices (no metadata)."""
    return {"type": "CityJSON", "version": "2.0",
            "transform": {"scale": [scale] * 3, "translate": [float(t) for t in translate]},
            "CityObjects": city_objects, "vertices": vertices}


def _ring_ids(ids: np.ndarray) -> np.ndarray:
    """A ring's vertex ids without the repeats that vertices merging at the scale leave."""
    return ids[ids != np.roll(ids, 1)]


def _crs(epsg: int) -> str:
    return f"https://www.opengis.net/def/crs/EPSG/0/{int(epsg)}"


def _quantised(points: np.ndarray, translate: np.ndarray, scale: float):
    """Integer vertices of ``points`` under the transform, merged, and each point's vertex id."""
    quantised = np.round((points - translate) / scale).astype(np.int64)
    unique, index = np.unique(quantised, axis=0, return_inverse=True)
    return unique, index.reshape(-1)


def _extent(unique: np.ndarray, translate: np.ndarray, scale: float) -> list:
    return (unique.min(axis=0) * scale + translate).tolist() + (unique.max(axis=0) * scale + translate).tolist()


def model_status(model) -> str:
    """``"not closed"``, ``"explains little"`` (flagged ``"explains_little"``: not
    `result.ReconstructionResult.usable`), ``"doubtful"`` (any other flag) or ``"ok"``; a
    model without ``watertight`` (polygons alone) counts as closed."""
    flags = list(getattr(model, "flags", []) or [])
    if not bool(getattr(model, "watertight", True)):
        return "not closed"
    return "explains little" if "explains_little" in flags else "doubtful" if flags else "ok"


def model_attributes(model, seconds: float | None = None, timed: bool = True) -> dict:
    """Attributes of a result in the manner of 3DBAG's, for a Building.

    ``rmse`` (metres, the observed points to the model), ``points`` (observed, after thinning),
    ``faces``, ``status`` (``"ok"``, ``"doubtful"`` when `quality.QualityGate` flags it,
    ``"explains little"`` when it flags it ``"explains_little"``: not
    `result.ReconstructionResult.usable`, which `reconstruct` alone would have raised for; or
    ``"not closed"``), ``seconds`` (given, or the sum of the stage timings), the roof's
    heights ``b3_h_dak_min`` / ``_50p`` / ``_70p`` / ``_max`` (area-weighted over the roof
    faces, metres in the input's vertical frame, after 3DBAG's ``b3_h_dak_50p`` /
    ``b3_h_dak_70p``), ``b3_h_maaiveld`` (the model's ground height), and the share of faces
    inferred rather than seen (``o3d_building_inferred_share``: faces resting mainly on
    virtual or predicted support, or on none), ``o3d_building_completion_outside`` (the share
    of the airborne completion model's points beyond the footprint, where `"auto"` measured
    it: `result.ReconstructionResult.completion_outside`). ``timed=False`` leaves ``seconds`` out: the one
    attribute that differs between two runs of the same input, so that their files are
    byte-identical.
    """
    fit = getattr(model, "fit", None)
    flags = list(getattr(model, "flags", []) or [])
    attributes = {
        "rmse": None if fit is None or not np.isfinite(fit.rms) else round(float(fit.rms), 4),
        "points": int(getattr(model, "n_points", 0)),
        "faces": len(model.polygons),
        "status": model_status(model),
    }
    if timed:
        attributes["seconds"] = round(float(seconds if seconds is not None else sum(getattr(model, "timings", {}).values())), 3)
    heights = _roof_heights(model.polygons)
    if heights is not None:
        attributes.update({f"b3_h_dak_{k}": round(v, 3) for k, v in heights.items()})
    grounds = [p.outer[:, 2].mean() for p in model.polygons if p.label == "ground"]
    if grounds:
        attributes["b3_h_maaiveld"] = round(float(min(grounds)), 3)
    inferred = np.asarray(getattr(model, "inferred_share", []), dtype=float)
    if len(inferred) == len(model.polygons) and len(inferred):
        attributes["o3d_building_inferred_share"] = round(float(np.mean(inferred > 0.5)), 3)
    outside = float(getattr(model, "completion_outside", float("nan")))
    if np.isfinite(outside):
        # The airborne completion model's points beyond the model's footprint: over
        # `completion.policy.CompletionPolicy.max_outside` the flag "completion_extends".
        attributes["o3d_building_completion_outside"] = round(outside, 3)
    if flags:
        attributes["o3d_building_flags"] = flags
    return attributes


def _roof_heights(polygons, n_samples: int = 4000) -> dict | None:
    """Minimum, 50th, 70th percentile and maximum height of the roof faces, area-weighted
    (a fixed-seed sample of their surface), metres; None without a roof face."""
    from ..geometry.polygons import polygons_to_mesh, sample_triangles

    roofs = [p for p in polygons if p.label == "roof"]
    if not roofs:
        return None
    vertices, triangles, _ = polygons_to_mesh(roofs)
    z = sample_triangles(vertices, triangles, n_samples, np.random.default_rng(0))[0][:, 2]
    return {"min": float(vertices[:, 2].min()), "50p": float(np.quantile(z, 0.5)), "70p": float(np.quantile(z, 0.7)),
            "max": float(vertices[:, 2].max())}


def building_object(model, translate: np.ndarray, scale: float = 0.001, attributes: dict | None = None,
                    timed: bool = True):
    """One Building (LoD 2.2 Solid) and its integer vertices under a given transform.

    Parameters
    ----------
    model : ReconstructionResult or list of Polygon
    translate : (3,) float64
        The transform's translation (metres, input frame); vertices are stored as
        ``round((x - translate) / scale)``.
    scale : float
    attributes : dict, optional
        Added to the result's own (`model_attributes`).

    Returns
    -------
    building : dict
        The ``CityObjects`` entry; its vertex ids index ``vertices``.
    vertices : list of [int, int, int]
    """
    polygons = list(getattr(model, "polygons", model))
    if not polygons:
        raise ValueError("the model has no polygons to export")
    rings = [[p.outer] + list(p.holes) for p in polygons]
    unique, index = _quantised(np.concatenate([r for face in rings for r in face]), np.asarray(translate, dtype=float), scale)

    surfaces, values, cursor = [], [], 0
    for polygon, face in zip(polygons, rings):
        surface = []
        for ring_number, ring in enumerate(face):
            ids = index[cursor:cursor + len(ring)]
            cursor += len(ring)
            ids = _ring_ids(ids)
            if len(ids) < 3:
                if ring_number == 0:
                    raise ValueError(f"a {polygon.label} polygon collapses below three vertices at scale {scale} m")
                continue
            surface.append(ids.tolist())
        surfaces.append(surface)
        values.append(list(_SEMANTICS).index(polygon.label))

    semantics = _semantics(model, polygons, values)
    geometry = {"type": "Solid", "lod": "2.2", "boundaries": [surfaces], "semantics": semantics}
    building = {"type": "Building", "geographicalExtent": _extent(unique, translate, scale), "geometry": [geometry]}
    extra = _building_attributes(model, attributes, timed)
    if extra:
        building["attributes"] = extra
    return building, unique.tolist()


def _semantics(model, polygons: list, values: list) -> dict:
    """The Solid's semantics: a surface a label, or with a completion one a face, each saying how
    much of its support was predicted rather than observed (CityJSON semantic objects take
    extra attributes)."""
    # An OuterCeilingSurface (a face pointing down over another part) is listed where there is one.
    used = {p.label for p in polygons}
    semantics = {"surfaces": [{"type": t} for k, t in _SEMANTICS.items() if k != "ceiling" or k in used], "values": [values]}
    shares = np.asarray(getattr(model, "predicted_share", np.zeros(0)), dtype=float)
    if getattr(model, "n_predicted", 0) and len(shares) == len(polygons):
        semantics = {"surfaces": [{"type": _SEMANTICS[p.label], "o3d_building_predicted_share": round(float(x), 3)}
                                  for p, x in zip(polygons, shares)],
                     "values": [list(range(len(polygons)))]}
    return semantics


def _building_attributes(model, attributes: dict | None, timed: bool) -> dict:
    """A model's Building attributes: `model_attributes`, the caller's, and what the model's
    reports say of its completion, selection, roof, walls and outline."""
    extra = model_attributes(model, timed=timed) if hasattr(model, "polygons") else {}
    extra.update(attributes or {})
    if hasattr(model, "volume"):
        extra.setdefault("o3d_building_volume_m3", round(float(model.volume), 3))
    if getattr(model, "n_predicted", 0):
        extra.setdefault("o3d_building_predicted_faces", int(model.predicted_faces))
    if getattr(model, "predictions_given", 0):
        # How many of a completion's points were used: those on seen surfaces, on a roof the
        # walls show, or scattered about a wall under a roof the scan saw whole, are dropped
        # (`result.ReconstructionResult.predictions_kept`, ``predictions_as_walls``).
        extra.setdefault("o3d_building_predictions_given", int(model.predictions_given))
        extra.setdefault("o3d_building_predictions_kept", int(model.predictions_kept))
        extra.setdefault("o3d_building_predictions_as_walls", int(getattr(model, "predictions_as_walls", 0)))
    solver = getattr(model, "solver", None)
    if solver is not None:
        # A selection stopped at its time limit keeps the incumbent HiGHS held then, which
        # depends on the machine's speed: another machine may give another model.
        extra.setdefault("o3d_building_selection", solver.status)
    roof = getattr(model, "roof", None)
    if roof is not None and roof.lacks_roof:
        extra.setdefault("o3d_building_roof_inferred", roof.from_walls or "none")
    if roof is not None and getattr(roof, "cut_top", False):
        # The walls' sloped tops were a cut's edge, not the roof: the roof is the completion's.
        extra.setdefault("o3d_building_roof_cut_top", True)
    walls = getattr(model, "walls", None)
    if walls is not None and walls.outline_segments:
        # How much of the outline scanned walls stand on, and how much the walls stage closed
        # as a hole's edge (a crop, an occlusion): where the rest of the walls came from.
        extra.setdefault("o3d_building_walls_seen_share", round(float(walls.seen_share), 3))
        extra.setdefault("o3d_building_hole_share", round(float(walls.hole_share), 3))
    if walls is not None and walls.outline_area > 0:
        # The plan area the points drew and how much of it the model builds on: under 0.9 the
        # model left part of it out (`quality.QualityGate.min_outline_fill`).
        extra.setdefault("o3d_building_outline_area_m2", round(float(walls.outline_area), 2))
        fill = float(getattr(model, "outline_fill", float("nan")))
        if np.isfinite(fill):
            extra.setdefault("o3d_building_outline_fill", round(fill, 3))
    unobserved = float(getattr(model, "unobserved", float("nan")))
    if np.isfinite(unobserved):
        # The share of the plan over no scanned point: there the model is a guess
        # (`quality.QualityGate.max_unobserved`).
        extra.setdefault("o3d_building_unobserved_share", round(unobserved, 3))
    return extra


def footprint_object(footprint, ground_z: float, translate: np.ndarray, scale: float = 0.001,
                     attributes: dict | None = None):
    """A Building with its footprint alone (LoD 0 MultiSurface at ``ground_z``): the stand-in
    for a building that could not be modelled, its ``attributes`` saying why.

    Parameters
    ----------
    footprint : shapely Polygon
        In the input's frame (metres); holes kept.
    ground_z : float
        Height of the surface (metres, input frame).

    Returns
    -------
    building : dict
    vertices : list of [int, int, int]
    """
    import shapely

    polygon = shapely.geometry.polygon.orient(footprint, sign=1.0)  # outer ring counter-clockwise
    rings = [np.asarray(polygon.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in polygon.interiors]
    rings = [np.column_stack([r[:, :2], np.full(len(r), float(ground_z))]) for r in rings]
    unique, index = _quantised(np.concatenate(rings), np.asarray(translate, dtype=float), scale)
    surface, cursor = [], 0
    for ring in rings:
        ids = _ring_ids(index[cursor:cursor + len(ring)])
        cursor += len(ring)
        if len(ids) >= 3:
            surface.append(ids.tolist())
    if not surface:
        raise ValueError("the footprint collapses below three vertices at this scale")
    geometry = {"type": "MultiSurface", "lod": "0", "boundaries": [surface]}
    building = {"type": "Building", "geographicalExtent": _extent(unique, translate, scale), "geometry": [geometry]}
    if attributes:
        building["attributes"] = dict(attributes)
    return building, unique.tolist()


# An LoD 1 block's semantic surfaces, indexed by its values: 0 ground, 1 wall, 2 roof.
_BLOCK_SURFACES = ({"type": "GroundSurface"}, {"type": "WallSurface"}, {"type": "RoofSurface"})


def block_geometry(footprint, ground_z: float, top_z: float, translate: np.ndarray, scale: float = 0.001,
                   first_vertex: int = 0, lod: str = "1.2"):
    """An LoD 1 block: the footprint extruded from ``ground_z`` to ``top_z`` (metres, input
    frame), a Solid with ground, wall and roof surfaces, outward-oriented, holes kept.

    Returns
    -------
    geometry : dict
        Its vertex ids start at ``first_vertex`` (the vertices of the Building's other
        geometries come first).
    vertices : list of [int, int, int]
    """
    import shapely

    polygon = shapely.geometry.polygon.orient(footprint, sign=1.0)  # outer ring counter-clockwise, holes clockwise
    rings = [np.asarray(polygon.exterior.coords)[:-1, :2]] + [np.asarray(r.coords)[:-1, :2] for r in polygon.interiors]
    rings = [ring for ring in rings if len(ring) >= 3]
    if not rings or not top_z > ground_z:
        raise ValueError(f"no block: {len(rings)} rings, top {top_z:.3f} m not above ground {ground_z:.3f} m")
    flat = np.concatenate(rings)
    points = np.concatenate([np.column_stack([flat, np.full(len(flat), ground_z)]), np.column_stack([flat, np.full(len(flat), top_z)])])
    unique, index = _quantised(points, np.asarray(translate, dtype=float), scale)
    index = index + first_vertex
    starts = np.cumsum([0] + [len(r) for r in rings])
    ground, roof, walls = [], [], []
    for a, b in zip(starts[:-1], starts[1:]):
        bottom, top = index[a:b], index[len(flat) + a:len(flat) + b]
        kept = bottom != np.roll(bottom, 1)  # a vertex the scale merged with the one before it
        bottom, top = bottom[kept], top[kept]
        if len(bottom) < 3:
            continue
        ground.append(bottom[::-1].tolist())
        roof.append(top.tolist())
        walls += [[[int(i), int(j), int(k), int(m)]] for i, j, k, m in zip(bottom, np.roll(bottom, -1), np.roll(top, -1), top)]
    if not ground:
        raise ValueError(f"the footprint collapses below three vertices at scale {scale} m")
    surfaces = [ground, *walls, roof]
    values = [0] + [1] * len(walls) + [2]
    semantics = {"surfaces": [dict(surface) for surface in _BLOCK_SURFACES], "values": [values]}
    return {"type": "Solid", "lod": lod, "boundaries": [surfaces], "semantics": semantics}, unique.tolist()


def stepped_geometry(parts: list, ground_z: float, translate: np.ndarray, scale: float = 0.001, first_vertex: int = 0,
                     lod: str = "1.3"):
    """An LoD 1.3 block: a CompositeSolid of `block_geometry` prisms, one a part of the
    footprint, each from ``ground_z`` to its own height.

    A CompositeSolid (which CityJSON allows a Building, where it does not allow a MultiSolid),
    not one Solid: the parts touch along walls that a lower part shares with only the foot of a
    higher one's, which a single shell would have to split face by face. Their interiors do not
    meet (the parts partition the footprint) and each touches another along a wall.

    Parameters
    ----------
    parts : list of (shapely Polygon or MultiPolygon, float)
        The footprint's parts and their roof heights (`city.blocks.height_tiers`); a part not
        above the ground is left out.

    Returns
    -------
    geometry, vertices : as `block_geometry`'s. Raises ValueError where no part is left.
    """
    import shapely

    solids, values, vertices = [], [], []
    for region, top in parts:
        for polygon in shapely.get_parts(region):
            try:
                block, more = block_geometry(polygon, ground_z, top, translate, scale, first_vertex + len(vertices), lod)
            except ValueError:
                continue  # a sliver the scale collapses, or a part at the ground
            solids.append(block["boundaries"])
            values.append(block["semantics"]["values"])
            vertices += more
    if not solids:
        raise ValueError("no part of the footprint stands above the ground")
    surfaces = [dict(surface) for surface in _BLOCK_SURFACES]
    return {"type": "CompositeSolid", "lod": lod, "boundaries": solids, "semantics": {"surfaces": surfaces, "values": values}}, vertices


def cityjsonseq_header(translate, scale: float = 0.001, epsg: int | None = None) -> dict:
    """The first line of a CityJSONSeq: a ``CityJSON`` object with the shared ``transform``,
    no objects and no vertices (CityJSON 2.0, section 9)."""
    header = _document(translate, scale, {}, [])
    if epsg is not None:
        header["metadata"] = {"referenceSystem": _crs(epsg)}
    return header


def cityjson_feature(object_id: str, building: dict, vertices: list) -> dict:
    """One ``CityJSONFeature`` line: the Building and its own vertices (ids from 0)."""
    return {"type": "CityJSONFeature", "id": object_id, "CityObjects": {object_id: building}, "vertices": vertices}


def _shifted(boundaries, offset: int):
    """Nested boundary lists with every vertex id moved by ``offset``."""
    if isinstance(boundaries, list):
        return [_shifted(b, offset) for b in boundaries]
    return boundaries + offset


def merge_features(features, translate, scale: float = 0.001, epsg: int | None = None) -> dict:
    """One CityJSON 2.0 document holding the Buildings of several `cityjson_feature` objects
    that share a transform (``translate``, ``scale``): their vertex lists concatenated, each
    geometry's ids moved to its building's place in the list."""
    city_objects, vertices = {}, []
    for feature in features:
        offset = len(vertices)
        for name, city_object in feature["CityObjects"].items():
            city_object = dict(city_object)
            city_object["geometry"] = [{**g, "boundaries": _shifted(g["boundaries"], offset)}
                                       for g in city_object.get("geometry", [])]
            city_objects[name] = city_object
        vertices.extend(feature["vertices"])
    document = _document(translate, scale, city_objects, vertices)
    if vertices:
        ints = np.asarray(vertices, dtype=np.int64)
        document["metadata"] = {"geographicalExtent": _extent(ints, np.asarray(translate, dtype=float), scale)}
    if epsg is not None:
        document.setdefault("metadata", {})["referenceSystem"] = _crs(epsg)
    return document


def write_cityjsonseq(features, path, translate, scale: float = 0.001, epsg: int | None = None) -> Path:
    """Write a CityJSONSeq (``.city.jsonl``): `cityjsonseq_header`, then one feature a line.

    Parameters
    ----------
    features : iterable of dict
        `cityjson_feature` objects whose vertices use the same ``translate`` and ``scale``.
    """
    path = Path(os.fspath(path))
    try:
        with open(path, "w", encoding="utf-8") as handle:
            handle.write(json.dumps(cityjsonseq_header(translate, scale, epsg), separators=(",", ":")) + "\n")
            for feature in features:
                handle.write(json.dumps(feature, separators=(",", ":")) + "\n")
    except OSError as exc:
        raise MeshWriteError(f"{path}: {exc}") from exc
    return path


def write_cityjson(model, path, **kwargs) -> Path:
    """Write `to_cityjson` (same keywords) to ``path`` (``.json``, conventionally ``.city.json``)."""
    return write_document(to_cityjson(model, **kwargs), path)


def write_document(document: dict, path) -> Path:
    """Write a CityJSON document (compact JSON, one line) to ``path``; `MeshWriteError` on failure."""
    path = Path(os.fspath(path))
    try:
        path.write_text(json.dumps(document, separators=(",", ":")) + "\n", encoding="utf-8")
    except OSError as exc:
        raise MeshWriteError(f"{path}: {exc}") from exc
    return path
