"""Party walls: do neighbours whose footprints share an edge share their wall?

    python benchmarks/party_walls.py          # the shared Amsterdam tile pair, BAG footprints

Each footprint the tiles cover is reconstructed on its own (`reconstruct_tile`, the footprint as
its outline). For every pair of footprints whose boundaries share more than ``--min-shared``
metres, the two LoD 2.2 solids' plans (their GroundSurface polygons) are compared near the
shared edge (within ``--band`` metres of it):

- overlap: the plan area that both solids claim (m^2), and that area times the lower of the
  two roofs' 70th-percentile heights over the ground (m^3, an estimate of the overlap volume);
- gap: the area of the two footprints near the shared edge that neither solid covers (m^2).

Writes ``benchmarks/results/party_walls.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from o3d_building.city.tile import TileConfig, reconstruct_tile  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data" / "amsterdam_tiles"


def solid_plan(building, transform: dict):
    """The plan (shapely) of a tile building's LoD 2.2 solid under the CityJSONSeq header's
    ``transform``: the union of its GroundSurfaces; None where it has none."""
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
    return shapely.union_all([shapely.Polygon(r).buffer(0) for r in rings]) if rings else None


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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--band", type=float, default=1.0)
    parser.add_argument("--min-shared", type=float, default=1.0)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "tile.city.jsonl"
        buildings = reconstruct_tile(sorted(DATA.glob("*.laz")), DATA / "bag_footprints.geojson", out, config=TileConfig(time_limit=None))
        transform = json.loads(out.read_text().splitlines()[0])["transform"]
    from o3d_building.io.footprints import read_footprint_layer

    footprints = {f.id: f.polygon for f in read_footprint_layer(DATA / "bag_footprints.geojson")}
    plans = {b.id: solid_plan(b, transform) for b in buildings}
    attributes = {b.id: b.feature["CityObjects"][b.id]["attributes"] for b in buildings}
    heights = {i: a.get("b3_h_dak_70p", 0.0) - a.get("b3_h_maaiveld", 0.0) for i, a in attributes.items()}
    modelled = {i for i, p in plans.items() if p is not None}
    found = [p for p in pairs({i: footprints[i] for i in plans}, args.min_shared)]
    rows = [measure(p, footprints, plans, heights, args.band) for p in found if p[0] in modelled and p[1] in modelled]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    lines = [f"# Party walls ({time.strftime('%Y-%m-%d')}, {commit})", "",
             f"Command: `{' '.join(['python benchmarks/party_walls.py', *(argv if argv is not None else sys.argv[1:])])}`"
             f". The shared Amsterdam tile pair with its BAG footprints: {len(buildings)} footprints on the tiles, "
             f"{len(modelled)} with an LoD 2.2 solid, {len(found)} neighbouring pairs (boundaries sharing more than "
             f"{args.min_shared} m), {len(rows)} of them both modelled; {time.perf_counter() - start:.0f} s. "
             f"Measured within {args.band} m of the shared edge.", ""]
    if rows:
        overlap = np.array([r["overlap_m2"] for r in rows])
        gap = np.array([r["gap_m2"] for r in rows])
        lines += ["| measure | median | p90 | max | pairs over 0.1 |", "|---|---|---|---|---|"]
        for name, values in (("overlap (m^2)", overlap), ("overlap volume (m^3, estimate)", np.array([r["overlap_m3"] for r in rows])),
                             ("gap (m^2)", gap)):
            lines.append(f"| {name} | {np.median(values):.3f} | {np.percentile(values, 90):.3f} | {values.max():.3f} | "
                         f"{int(np.sum(values > 0.1))} of {len(values)} |")
        lines += ["", "| pair | shared edge (m) | overlap (m^2) | gap (m^2) |", "|---|---|---|---|"]
        lines += [f"| {r['a']} / {r['b']} | {r['shared_m']:.1f} | {r['overlap_m2']:.3f} | {r['gap_m2']:.3f} |" for r in rows]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "party_walls.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
