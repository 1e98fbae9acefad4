"""Command line: ``o3d-building``."""

from __future__ import annotations

import argparse
import sys

from .city.workers import ENGINES
from .errors import BuildingError


def _cmd_sample(args) -> int:
    from . import samples

    if args.name is None:
        for name in samples.names():
            print(name, samples.info(name))
        return 0
    cloud = samples.load(args.name)
    truth = samples.truth(args.name)
    print(f"sample {args.name!r}: {len(cloud.points)} points from {samples.path(args.name).name}")
    print(truth.summary())
    return 0


def _cmd_demo(args) -> int:
    from . import samples
    from .pipeline import reconstruct

    cloud = samples.load(args.sample)
    truth = samples.truth(args.sample)
    print(f"sample {args.sample!r}: {len(cloud.points)} points; truth: {truth.summary()}")
    result = reconstruct(cloud, return_result=True)
    error = (result.volume - truth.volume) / truth.volume
    print(f"model: {result.summary()}; volume error {100 * error:+.2f}%")
    if args.output:
        from .io.clouds import write_mesh

        print(f"wrote {write_mesh(result.mesh, args.output)}")
    return 0 if result.usable else 1


def _cmd_reconstruct(args) -> int:
    from .completion.network import bundled_model
    from .io.clouds import read_point_cloud, write_mesh
    from .pipeline import ReconstructionConfig, reconstruct
    from .reconstruction.select import SelectConfig
    from .reconstruction.walls import WallConfig

    cloud = read_point_cloud(args.input, classes=args.classes)
    config = ReconstructionConfig(
        walls=WallConfig(mode=args.walls, ground_z=args.ground_z),
        select=SelectConfig(time_limit=args.time_limit),
        complete={"auto": "auto", "on": True, "off": False}[args.complete],
        completion_model=bundled_model(args.completion_model) if args.completion_model else None,
    )
    predicted = read_point_cloud(args.predicted) if args.predicted else None
    result = reconstruct(cloud, config, return_result=True, footprint=args.footprint, predicted=predicted)
    if not result.usable:
        print(f"o3d-building: error: {args.input}: {result.unusable_reason} ({result.summary()})", file=sys.stderr)
        return 1
    if str(args.output).lower().endswith(".json"):
        from .io.cityjson import write_cityjson

        write_cityjson(result, args.output, epsg=args.epsg)
    else:
        write_mesh(result.mesh, args.output)
    print(f"{args.input}: {len(cloud.points)} points -> {args.output}: {result.summary()}")
    return 0


def _cmd_batch(args) -> int:
    from pathlib import Path

    from .city.batch import reconstruct_files
    from .io.clouds import POINT_FORMATS

    paths = []
    for item in args.inputs:
        item = Path(item)
        paths += sorted(p for p in item.iterdir() if p.suffix.lower() in POINT_FORMATS) if item.is_dir() else [item]
    try:
        items = reconstruct_files(paths, args.output_dir, fmt=args.format, workers=args.workers, engine=args.engine,
                                  epsg=args.epsg, time_limit=args.time_limit if args.time_limit > 0 else None,
                                  resume=args.resume, progress=not args.quiet, scheduler=args.scheduler,
                                  merge=args.merge)
    except KeyboardInterrupt:
        print(f"o3d-building: interrupted; {Path(args.output_dir) / 'summary.csv'} lists the buildings that finished",
              file=sys.stderr)
        return 130
    for item in items:
        print(f"{item.source}: {'ok' if item.ok else item.status.upper()} {item.seconds:.2f} s: {item.message}")
    failed = sum(not item.ok for item in items)
    print(f"{len(items) - failed}/{len(items)} buildings reconstructed into {args.output_dir} (summary.csv lists each)")
    return 0 if failed == 0 else 1


def _cmd_tile(args) -> int:
    from .city.tile import TileConfig, reconstruct_tile

    if not args.output.endswith(".jsonl"):
        raise BuildingError(f"{args.output}: a tile is written as CityJSONSeq, name it .city.jsonl")
    attributes = False if args.no_attributes else tuple(args.attributes.split(",")) if args.attributes else True
    config = TileConfig(classes=tuple(args.classes) if args.classes else None, ground_classes=tuple(args.ground_classes),
                        buffer=args.buffer, workers=args.workers, time_limit=args.time_limit if args.time_limit > 0 else None,
                        lods=tuple(args.lod), attributes=attributes, all_footprints=args.all_footprints,
                        engine=args.engine, scheduler=args.scheduler, walls_on_footprint=not args.model_walls,
                        fallback=not args.no_fallback)
    buildings = reconstruct_tile(args.tile, args.footprints, args.output, id_field=args.id_field, config=config, epsg=args.epsg,
                                 resume=args.resume, layer=args.layer)
    counts = {status: sum(b.status == status for b in buildings)
              for status in ("ok", "doubtful", "not closed", "failed", "timeout", "crashed", "no points")}
    for building in buildings:
        if building.status != "ok":
            print(f"{building.id}: {building.status}: {building.error or 'see its attributes'}", file=sys.stderr)
    print(f"{len(buildings)} footprints -> {args.output}: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n))
    return 0 if counts["ok"] + counts["doubtful"] + counts["no points"] == len(buildings) else 1


def _cmd_render(args) -> int:
    from .render import render

    path = render(args.model, args.output, points=args.points, size=(args.width, args.height), azimuth=args.azimuth,
                  elevation=args.elevation, backend=args.backend, title=args.title or "")
    print(f"{args.model} -> {path}")
    return 0


def _tile_parser(sub) -> None:
    from .city.tile import LODS

    tile = sub.add_parser("tile", help="reconstruct every footprint that LiDAR tiles cover into one CityJSONSeq")
    tile.add_argument("tile", nargs="+",
                      help="point cloud tiles: files, folders or globs (.las .laz, classified; or .ply, all points building points)")
    tile.add_argument("--footprints", required=True, help="footprints (.geojson, City3D's .obj, or any layer GDAL reads: .gpkg .shp ...)")
    tile.add_argument("--layer", default=None, help="the footprint file's layer (default: the first)")
    tile.add_argument("--lod", nargs="+", choices=list(LODS), default=list(LODS),
                      help=f"LoDs each building gets (default: {' '.join(LODS)})")
    tile.add_argument("--attributes", default=None, help="footprint fields to carry, comma-separated (default: all)")
    tile.add_argument("--no-attributes", action="store_true", help="carry no footprint field")
    tile.add_argument("--all-footprints", action="store_true",
                      help="also write the footprints no tile covers (LoD 0, status 'no points')")
    tile.add_argument("--model-walls", action="store_true",
                      help="keep each LoD 2.2 model's walls as reconstructed (default: its roof on its footprint, "
                           "so neighbours share their party walls)")
    tile.add_argument("--no-fallback", action="store_true",
                      help="give a building that could not be modelled no LoD 2.2 (default: its LoD 1.2 block, "
                           "o3d_building_extrusion_mode 'lod12_fallback')")
    tile.add_argument("-o", "--output", required=True, help="CityJSONSeq to write (.city.jsonl)")
    tile.add_argument("--id-field", default=None, help="footprint property holding the building id (default: numbered)")
    tile.add_argument("--classes", type=int, nargs="*", default=[6], help="LAS classes of building points (default: 6)")
    tile.add_argument("--ground-classes", type=int, nargs="*", default=[2], help="LAS classes of ground points (default: 2)")
    tile.add_argument("--buffer", type=float, default=0.5, help="metres a footprint is grown by for its points (default 0.5)")
    tile.add_argument("--workers", type=int, default=1, help="parallel processes")
    tile.add_argument("--engine", choices=list(ENGINES), default="process",
                      help="our process pool (default; with the time limit), or a dask cluster (the dask extra)")
    tile.add_argument("--scheduler", default=None,
                      help="with --engine dask: a running scheduler's address (default: a LocalCluster of --workers)")
    tile.add_argument("--time-limit", type=float, default=600.0,
                      help="wall-clock seconds a building may take before it is stopped (default 600; 0: none)")
    tile.add_argument("--epsg", type=int, default=None, help="the tiles' EPSG code (default: from the LAS headers' WKT); footprints in another CRS are reprojected to it")
    tile.add_argument("--resume", action="store_true",
                      help="keep the buildings an earlier run to OUTPUT finished (also a stopped run's OUTPUT.part); "
                           "run the rest, and those it stopped at the time limit")
    tile.set_defaults(func=_cmd_tile)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="o3d-building",
        description="Watertight LoD-2 building models from (incomplete) point clouds.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sample = sub.add_parser("sample", help="list the bundled samples, or summarise one")
    sample.add_argument("name", nargs="?", help="sample name (omit to list them)")
    sample.set_defaults(func=_cmd_sample)
    demo = sub.add_parser("demo", help="run the main job on a bundled sample building")
    demo.add_argument("sample", nargs="?", default="gable", help="sample name (default: gable)")
    demo.add_argument("-o", "--output", help="also write the model (.obj or .ply)")
    demo.set_defaults(func=_cmd_demo)
    rec = sub.add_parser("reconstruct", help="reconstruct a closed LoD-2 model from a point cloud file")
    rec.add_argument("input", help="point cloud (.ply .pcd .xyz .pts .txt .las .laz)")
    rec.add_argument("-o", "--output", required=True, help="model file (.obj, .ply, or .json for CityJSON 2.0)")
    rec.add_argument("--epsg", type=int, default=None, help="EPSG code of the input's frame, recorded in CityJSON output")
    rec.add_argument("--walls", choices=["auto", "always", "never"], default="auto",
                     help="infer walls and ground for scans lacking them (default: auto)")
    rec.add_argument("--ground-z", type=float, default=None, help="ground height in the input frame (metres)")
    rec.add_argument("--footprint", default=None, help="footprint ring (GeoJSON or OBJ) replacing the roof outline")
    rec.add_argument("--classes", type=int, nargs="*", default=None, help="LAS classes to keep (e.g. 6)")
    rec.add_argument("--time-limit", type=float, default=10.0, help="MILP wall-clock limit (seconds)")
    rec.add_argument("--complete", nargs="?", choices=["auto", "on", "off"], default="auto", const="on",
                     help="completion network: auto (default: only when the scan's own model shows a hole), "
                          "on (always; --complete alone), off")
    rec.add_argument("--completion-model", default=None,
                     help="the completion network: a bundled one's name (cpu_mix, the default; cpu_roof, trained on "
                          "real airborne roofs, which auto takes for an airborne scan whose outline looks cut) or an .onnx path")
    rec.add_argument("--predicted", default=None,
                     help="points another completion predicted for the missing region (a point cloud file in the input's frame)")
    rec.set_defaults(func=_cmd_reconstruct)
    batch = sub.add_parser("batch", help="reconstruct many files (or folders of them), one model each")
    batch.add_argument("inputs", nargs="+", help="point cloud files or folders")
    batch.add_argument("-o", "--output-dir", required=True, help="folder for the models")
    batch.add_argument("--format", choices=[".obj", ".ply", ".city.json", ".city.jsonl"], default=".obj",
                       help="one model file a building, or .city.jsonl: one CityJSONSeq for the folder")
    batch.add_argument("--time-limit", type=float, default=600.0,
                       help="wall-clock seconds a building may take before it is stopped (default 600; 0: none)")
    batch.add_argument("--merge", action="store_true", help="with --format .city.json: one CityJSON file for the folder")
    batch.add_argument("--resume", action="store_true", help="skip buildings whose output exists and is valid")
    batch.add_argument("--quiet", action="store_true", help="no progress bar")
    batch.add_argument("--workers", type=int, default=1, help="parallel processes")
    batch.add_argument("--engine", choices=list(ENGINES), default="process")
    batch.add_argument("--scheduler", default=None,
                       help="with --engine dask: a running scheduler's address (default: a LocalCluster of --workers)")
    batch.add_argument("--epsg", type=int, default=None, help="EPSG code recorded in CityJSON output")
    batch.set_defaults(func=_cmd_batch)
    _tile_parser(sub)
    view = sub.add_parser("render", help="draw a model (faces coloured roof / wall / ground) and its points to a PNG")
    view.add_argument("model", help="model file (.obj, .ply, or .city.json with semantics)")
    view.add_argument("--points", default=None, help="point cloud file drawn over the faces")
    view.add_argument("-o", "--output", required=True, help="PNG to write")
    view.add_argument("--width", type=int, default=800)
    view.add_argument("--height", type=int, default=600)
    view.add_argument("--azimuth", type=float, default=-60.0, help="degrees about +z from +x")
    view.add_argument("--elevation", type=float, default=30.0, help="degrees above the horizon")
    view.add_argument("--backend", choices=["auto", "open3d", "matplotlib"], default="auto")
    view.add_argument("--title", default=None)
    view.set_defaults(func=_cmd_render)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BuildingError as exc:
        print(f"o3d-building: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
