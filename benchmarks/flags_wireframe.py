"""The quality flags against a real truth: Building3D's roof wireframes.

    python benchmarks/flags_wireframe.py              # about a minute on 2 cores
    python benchmarks/flags_wireframe.py --views 5    # crops from PF-Net's five viewpoints, about 3 minutes

`benchmarks/rules.py` judges its flags where a truth exists: the synthetic buildings, and real
crops against the whole scan's own model. A whole real scan has no truth there, so whether a
flag on it is right is not measured. Building3D's 43 Tallinn roofs each come with a roof
wireframe drawn by people (``../shared/data/building3d/wireframe``): its edges give the
building's plan, a truth that no model of ours made.

For each Building3D scan, whole and cropped by 25% from the top viewpoint (`incomplete.
real_cases`, as `rules.py`'s ``real_crops``; ``--views N``: from each of PF-Net's first N
viewpoints instead), with the default config:

- ``plan_difference``: the area of the symmetric difference between the model's plan (its
  ground faces' union, courtyards open: `quality.open_plan`) and the wireframe's plan
  (`wireframe_plan`), over the wireframe plan's area;
- the model's flags.

A model is ``off`` when its plan difference is over ``--off`` (0.12 by default, with the counts
at 0.10 and 0.15 too); a crop also when its volume is more than 5% off the whole scan's model
(`rules.py`'s truth). The threshold sits in the gap of the whole models' own differences: at
cc24c62 the 36 whole models nearest the wireframe lie at 0.029-0.096, the next at 0.140. The
plan says nothing of the roof's height: a model with the right plan and a wrong roof is not
off here (a crop's volume test sees that). Per flag and half (first: the half the flags were
tuned on; second: held out): the models it marks, how many of them are off, and how many
unmarked models are off. Writes ``benchmarks/results/flags_wireframe.md`` and
``flags_wireframe.csv`` (a row a model).
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

import o3d_building as ob  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data" / "building3d"
#: The plan differences the table counts ``off`` at, besides ``--off``.
ALSO_AT = (0.10, 0.15)


def wireframe_plan(path, width: float = 0.3):
    """The plan (shapely Polygon or MultiPolygon, the file's x, y) of a roof wireframe OBJ
    (``v x y z`` vertices, ``l i j`` edges): its edges grown by ``width`` (metres), every
    enclosed area filled, shrunk back by ``width``. Growing closes the small gaps a drawn
    wireframe leaves between edges that should meet (polygonising the edges alone lost whole
    faces of some); a courtyard is filled too."""
    import shapely

    vertices, edges = [], []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "v":
            vertices.append([float(x) for x in parts[1:3]])
        elif parts and parts[0] == "l":
            edges.append([int(i) - 1 for i in parts[1:3]])
    if not edges:
        raise ValueError(f"{path}: no edges")
    lines = shapely.linestrings(np.asarray(vertices)[np.asarray(edges)])
    grown = shapely.union_all(shapely.buffer(lines, width))
    filled = shapely.union_all([shapely.Polygon(part.exterior) for part in shapely.get_parts(grown)])
    return filled.buffer(-width, join_style="mitre")


def plan_difference(model_plan, truth_plan) -> float:
    """Area of the symmetric difference of two plans over the truth's area (0: the same)."""
    common = model_plan.intersection(truth_plan).area
    return float((model_plan.area + truth_plan.area - 2.0 * common) / truth_plan.area)


def cases(views: int = 1) -> list:
    """(kind, half, stem, view, points, whole scan's model volume or None) for every Building3D
    scan whole (view -1) and cropped, the crops as `incomplete.real_cases` draws them with
    ``views``."""
    import incomplete

    files = sorted((DATA / "xyz").glob("*.xyz"))
    half = len(files) // 2
    out = [("whole", "first" if k < half else "second", path.stem, -1,
            np.asarray(ob.read_point_cloud(str(path)).points), None) for k, path in enumerate(files)]
    for label, _, stem, view, kept, _, _, volume, _ in incomplete.real_cases(10**6, views=views):
        if label.startswith("building3d"):
            out.append(("crop", label.rsplit("_", 1)[1], stem, view, kept, volume))
    return out


def run_case(case) -> dict:
    from o3d_building.reconstruction.quality import open_plan

    kind, half, stem, view, points, volume = case
    row = {"kind": kind, "half": half, "building": stem, "view": view}
    try:
        result = ob.reconstruct(points, return_result=True)
    except ob.BuildingError as error:
        return {**row, "closed": False, "flags": "", "error": type(error).__name__}
    row.update(closed=result.watertight, flags=";".join(sorted(result.flags)), error="")
    if result.watertight:
        row["plan_difference"] = plan_difference(open_plan(result.polygons), wireframe_plan(DATA / "wireframe" / f"{stem}.obj"))
        if volume:
            row["volume_error"] = result.volume / volume - 1.0
    return row


def is_off(row: dict, threshold: float) -> bool | None:
    """A closed model's plan (or a crop's volume) off its truth; None for no closed model."""
    if not row.get("closed") or "plan_difference" not in row:
        return None
    return row["plan_difference"] > threshold or abs(row.get("volume_error", 0.0)) > 0.05


def flag_table(rows: list, threshold: float) -> list[str]:
    """Per kind, half and flag (and ``any flag``): marked, of them off, unmarked off."""
    lines = ["| models | half | flag | marked | of them off | unmarked off |", "|---|---|---|---|---|---|"]
    for kind in ("whole", "crop"):
        for half in ("first", "second"):
            judged = [r for r in rows if r["kind"] == kind and r["half"] == half and is_off(r, threshold) is not None]
            names = sorted({f for r in judged for f in r["flags"].split(";") if f})
            for name in [*names, "any flag"]:
                marked = [r for r in judged if (r["flags"] if name == "any flag" else name in r["flags"].split(";"))]
                rest = [r for r in judged if r not in marked]
                lines.append(f"| {kind} ({len(judged)}) | {half} | {name} | {len(marked)} | "
                             f"{sum(is_off(r, threshold) for r in marked)} | {sum(is_off(r, threshold) for r in rest)} of {len(rest)} |")
    return lines


def summary(rows: list, threshold: float) -> str:
    """Flagged models off and unflagged models off, whole scans and crops apart (nearly every
    crop is off, and flagged: together they would hide how the flags do on whole scans)."""
    parts = []
    for kind in ("whole", "crop"):
        judged = [r for r in rows if r["kind"] == kind and is_off(r, threshold) is not None]
        flagged = [r for r in judged if r["flags"]]
        off = sum(is_off(r, threshold) for r in flagged)
        parts.append(f"{kind}: {off} of {len(flagged)} flagged models off, "
                     f"{sum(is_off(r, threshold) for r in judged if not r['flags'])} of {len(judged) - len(flagged)} unflagged")
    whole = [r for r in rows if r["kind"] == "whole"]
    flagged_whole = sum(bool(r["flags"]) or not r.get("closed") for r in whole)
    return f"at {threshold:.2f}: " + "; ".join(parts) + f"; whole scans flagged or not closed {flagged_whole} of {len(whole)}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--off", type=float, default=0.12, help="plan difference over which a model is off")
    parser.add_argument("--views", type=int, default=1, help="crops from PF-Net's first N viewpoints (1: the top)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"{DATA} not found: this benchmark needs the shared Building3D data")
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run_case, cases(args.views), chunksize=2))
    tables.write_csv(RESULTS / "flags_wireframe.csv", rows,
                     ["kind", "half", "building", "view", "closed", "plan_difference", "volume_error", "flags", "error"])
    command = " ".join(["python benchmarks/flags_wireframe.py", *(argv if argv is not None else sys.argv[1:])])
    lines = ["# The flags against Building3D's wireframes (benchmarks/flags_wireframe.py)", "",
             f"{time.strftime('%Y-%m-%d')}, {tables.commit()}, `{command}`, {time.perf_counter() - start:.0f} s. "
             "A model is off when its plan differs from the wireframe's by more than the threshold (the symmetric "
             "difference's area over the wireframe plan's; a crop also when its volume is more than 5% off the whole "
             "scan's model). The module docstring says how the plans are made.", "",
             *(f"- {summary(rows, t)}" for t in (args.off, *ALSO_AT)), "",
             f"Per flag, off at {args.off:.2f}:", "", *flag_table(rows, args.off)]
    (RESULTS / "flags_wireframe.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
