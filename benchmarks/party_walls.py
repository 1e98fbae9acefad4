"""Party walls: do neighbours whose footprints share an edge share their wall?

    python benchmarks/party_walls.py          # the shared Amsterdam tile pair, BAG footprints

Each footprint the tiles cover is reconstructed on its own (`reconstruct_tile`, the footprint as
its outline), in two rows: ``as_reconstructed`` (`TileConfig.walls_on_footprint` off) and
``walls_on_footprint`` (the default: the model's roof put on its footprint,
`reconstruction.extrude`). For every pair of footprints whose boundaries share more than ``--min-shared``
metres, the two LoD 2.2 solids' plans (their GroundSurface polygons) are compared near the
shared edge (within ``--band`` metres of it):

- overlap: the plan area that both solids claim (m^2), and that area times the lower of the
  two roofs' 70th-percentile heights over the ground (m^3, an estimate of the overlap volume);
- gap: the area of the two footprints near the shared edge that neither solid covers (m^2).

A LoD 2.2 solid is the model, or where none could be made the LoD 1.2 block written in its
place (``o3d_building_extrusion_mode`` ``"lod12_fallback"``, counted apart): both are what a
user of the tile gets. Also the fit: each modelled building's median distance from its building points over its
footprint to its LoD 2.2 solid, and the median and 90th percentile of that over the buildings (m).

Writes ``benchmarks/results/party_walls.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

from o3d_building.city.tile import TileConfig, reconstruct_tile  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data" / "amsterdam_tiles"
#: Rows: the model as reconstructed, and its roof put on its footprint (the default).
VARIANTS = {"as_reconstructed": False, "walls_on_footprint": True}


def solid_plan(building, transform: dict):
    """The plan (shapely) of a tile building's LoD 2.2 solid under the CityJSONSeq header's
    ``transform``: the union of its GroundSurfaces (a closed model's whole underside,
    `polygons.label_for_normal`: every solid has one); None where it has no LoD 2.2 solid."""
    import shapely

    city_object = building.feature["CityObjects"][building.id]
    solids = [g for g in city_object.get("geometry", []) if g["type"] == "Solid" and g["lod"] == "2.2"]
    if not solids:
        return None
    vertices = np.asarray(building.feature["vertices"], dtype=float) * transform["scale"] + transform["translate"]
    solid = solids[0]
    kinds = [s["type"] for s in solid["semantics"]["surfaces"]]
    rings = [vertices[np.asarray(face[0])][:, :2] for face, value in zip(solid["boundaries"][0], solid["semantics"]["values"][0])
             if kinds[value] == "GroundSurface"]
    return shapely.union_all([shapely.Polygon(r).buffer(0) for r in rings])


def _unit_normal(ring: np.ndarray) -> np.ndarray:
    """(3,) the unit Newell normal of a (K, 3) ring (outward for a solid's face ring)."""
    centred = ring - ring.mean(axis=0)
    normal = np.cross(centred, np.roll(centred, -1, axis=0)).sum(axis=0)
    return normal / np.linalg.norm(normal)


def solid_mesh(building, transform: dict):
    """(V, 3), (T, 3): a tile building's LoD 2.2 solid, triangulated; None where it has none."""
    from o3d_building.geometry.polygons import triangulate_polygon

    city_object = building.feature["CityObjects"][building.id]
    solids = [g for g in city_object.get("geometry", []) if g["type"] == "Solid" and g["lod"] == "2.2"]
    if not solids:
        return None
    vertices = np.asarray(building.feature["vertices"], dtype=float) * transform["scale"] + transform["translate"]
    out_v, out_t, base = [], [], 0
    for face in solids[0]["boundaries"][0]:
        rings = [vertices[np.asarray(r)] for r in face]
        outer = rings[0]
        v, t = triangulate_polygon(outer, rings[1:], _unit_normal(outer))
        out_v.append(v)
        out_t.append(t + base)
        base += len(v)
    return np.concatenate(out_v), np.concatenate(out_t)


def fit(buildings, transform: dict, footprints: dict, points: np.ndarray) -> dict:
    """Building id -> median distance (m) from its building points over its footprint to its solid."""
    import open3d as o3d
    import shapely

    out = {}
    for building in buildings:
        mesh = solid_mesh(building, transform)
        if mesh is None:
            continue
        polygon = footprints[building.id]
        x0, y0, x1, y1 = polygon.bounds
        near = points[(points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)]
        near = near[shapely.contains_xy(polygon, near[:, 0], near[:, 1])]
        if len(near) == 0:
            continue
        origin = mesh[0].mean(axis=0)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor((mesh[0] - origin).astype(np.float32)), o3d.core.Tensor(mesh[1].astype(np.uint32)))
        distance = scene.compute_distance(o3d.core.Tensor((near - origin).astype(np.float32))).numpy()
        out[building.id] = float(np.median(distance))
    return out


def building_points() -> np.ndarray:
    """The tiles' building-class points (ASPRS 6)."""
    from o3d_building.city.gather import open_tiles, tile_chunks

    tiles = open_tiles(sorted(DATA.glob("*.laz")))
    return np.concatenate([b for item in tiles.items for b, _ in tile_chunks(item, (6,), (2,))])


def pairs(footprints: dict, min_shared: float) -> list:
    """Pairs of footprint ids whose boundaries share more than ``min_shared`` metres."""
    import shapely

    ids = list(footprints)
    tree = shapely.STRtree([footprints[i] for i in ids])
    out = []
    for a, b in zip(*tree.query([footprints[i] for i in ids], predicate="intersects")):
        if a < b:
            shared = footprints[ids[a]].boundary.intersection(footprints[ids[b]].boundary.buffer(0.01)).length
            if shared > min_shared:
                out.append((ids[a], ids[b], shared))
    return out


def measure(pair, footprints, plans, heights, band: float) -> dict:
    a, b, shared = pair
    edge = footprints[a].boundary.intersection(footprints[b].boundary.buffer(0.01))
    near = edge.buffer(band)
    plan_a, plan_b = plans[a], plans[b]
    overlap = plan_a.intersection(plan_b).intersection(near).area
    gap = footprints[a].union(footprints[b]).intersection(near).difference(plan_a.union(plan_b)).area
    return {"a": a, "b": b, "shared_m": shared, "overlap_m2": overlap, "overlap_m3": overlap * min(heights[a], heights[b]),
            "gap_m2": gap}


def run(args, footprints: dict, points: np.ndarray, config: TileConfig) -> dict:
    """The tile's buildings under ``config``, pairs measured, and fit."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "tile.city.jsonl"
        buildings = reconstruct_tile(sorted(DATA.glob("*.laz")), DATA / "bag_footprints.geojson", out,
                                     config=config)
        transform = json.loads(out.read_text().splitlines()[0])["transform"]
    plans = {b.id: solid_plan(b, transform) for b in buildings}
    attributes = {b.id: b.feature["CityObjects"][b.id]["attributes"] for b in buildings}
    heights = {i: a.get("b3_h_dak_70p", 0.0) - a.get("b3_h_maaiveld", 0.0) for i, a in attributes.items()}
    modelled = {i for i, p in plans.items() if p is not None}
    found = pairs({i: footprints[i] for i in plans}, args.min_shared)
    rows = [measure(p, footprints, plans, heights, args.band) for p in found if p[0] in modelled and p[1] in modelled]
    return {"buildings": buildings, "modelled": modelled, "found": found, "rows": rows,
            "fit": fit(buildings, transform, footprints, points), "seconds": time.perf_counter() - start,
            "flagged": sum(b.status == "doubtful" for b in buildings),
            "fallback": sum(a.get("o3d_building_extrusion_mode") == "lod12_fallback" for a in attributes.values())}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--band", type=float, default=1.0)
    parser.add_argument("--min-shared", type=float, default=1.0)
    args = parser.parse_args(argv)
    from o3d_building.io.footprints import read_footprint_layer

    footprints = {f.id: f.polygon for f in read_footprint_layer(DATA / "bag_footprints.geojson")}
    points = building_points()
    variants = {name: run(args, footprints, points, TileConfig(time_limit=None, walls_on_footprint=on))
                for name, on in VARIANTS.items()}
    commit = tables.commit()
    first = next(iter(variants.values()))
    lines = [f"# Party walls ({time.strftime('%Y-%m-%d')}, {commit})", "",
             f"Command: `{' '.join(['python benchmarks/party_walls.py', *(argv if argv is not None else sys.argv[1:])])}`"
             f". The shared Amsterdam tile pair with its BAG footprints: {len(first['buildings'])} footprints on the tiles, "
             f"{len(first['found'])} neighbouring pairs (boundaries sharing more than {args.min_shared} m). "
             f"Measured within {args.band} m of the shared edge.", "",
             "| variant | LoD 2.2 solids | flagged | pairs both modelled | overlap median / p90 / max (m^2) | pairs overlapping > 0.1 m^2 "
             "| overlap volume median / max (m^3) | gap median / p90 / max (m^2) | pairs with a gap > 0.1 m^2 | fit median / p90 (m) | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, v in variants.items():
        rows = v["rows"]
        overlap = np.array([r["overlap_m2"] for r in rows] or [0.0])
        volume = np.array([r["overlap_m3"] for r in rows] or [0.0])
        gap = np.array([r["gap_m2"] for r in rows] or [0.0])
        fits = np.array(list(v["fit"].values()) or [np.nan])
        lines.append(f"| {name} | {len(v['modelled'])} ({v['fallback']} fallback) | {v['flagged']} | {len(rows)} | {np.median(overlap):.3f} / {np.percentile(overlap, 90):.3f} / "
                     f"{overlap.max():.3f} | {int(np.sum(overlap > 0.1))} | {np.median(volume):.2f} / {volume.max():.2f} | "
                     f"{np.median(gap):.3f} / {np.percentile(gap, 90):.3f} / {gap.max():.3f} | {int(np.sum(gap > 0.1))} | "
                     f"{np.median(fits):.3f} / {np.percentile(fits, 90):.3f} | {v['seconds']:.0f} |")
    for name, v in variants.items():
        lines += ["", f"{name}:", "", "| pair | shared edge (m) | overlap (m^2) | gap (m^2) |", "|---|---|---|---|"]
        lines += [f"| {r['a']} / {r['b']} | {r['shared_m']:.1f} | {r['overlap_m2']:.3f} | {r['gap_m2']:.3f} |" for r in v["rows"]]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "party_walls.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
