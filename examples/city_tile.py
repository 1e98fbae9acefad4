"""A city tile: a classified LAS tile and its footprints in, one CityJSONSeq out.

Makes a small synthetic tile (three airborne-scanned buildings on scanned ground, in Dutch RD
coordinates), writes it as LAZ with its footprints as GeoJSON, and runs the tile workflow,
exactly what ``o3d-building tile tile.laz --footprints footprints.geojson -o tile.city.jsonl``
does.

    python examples/city_tile.py --out examples/out
"""

import argparse
from pathlib import Path

import o3d_building as ob
from o3d_building import synthetic


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="examples/out", help="folder for the outputs")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    tile = synthetic.make_tile(("gable", "hip", "L"), seed=0)
    las = tile.write_las(out / "tile.laz", epsg=28992)
    footprints = tile.write_footprints(out / "footprints.geojson", id_field="identificatie")
    buildings = ob.reconstruct_tile(las, footprints, out / "tile.city.jsonl", id_field="identificatie")
    for building, truth in zip(buildings, tile.buildings):
        attributes = building.feature["CityObjects"][building.id]["attributes"]
        print(f"{building.id}: {building.status}, {attributes.get('faces')} faces (truth {truth.n_polygons}), "
              f"RMS {attributes.get('rmse')} m, roof 70th percentile {attributes.get('b3_h_dak_70p')} m")
    print(f"wrote {out / 'tile.city.jsonl'}: a header and {len(buildings)} features")


if __name__ == "__main__":
    main()
