"""Can a model's own geometry tell a cut building from a whole one? Four signals, measured.

    python benchmarks/cut_signals.py          # about 6 minutes on 2 cores

Two failures of the flags motivate it:

- ``"completion_extends"`` (the airborne network puts its points beyond the model's plan) marks
  whole L-, T-, U-shaped and courtyard buildings, whose notch the network fills: 10 of the 80
  whole synthetic scans of `rules.py`, 5 of the 43 whole Building3D roofs;
- a crop that takes one side of a roof leaves a smaller building that fits its points well, and
  no flag says so: 36 of City3D's 222 five-view crops come back closed, over 5% off and unflagged.

For every default model (`reconstruct`, ``complete="auto"``) of the whole synthetic airborne
scans (`rules.py`'s), the whole real scans (City3D, Building3D) and their five-view 25% crops
(`incomplete.real_cases`), the signals are:

- ``outside_hull``: the share of the extent check's network points (the same points: its model,
  seed and sample) that lie outside the model's plan and outside the plan's convex hull grown by
  `CompletionPolicy.outside_margin`; a notch lies inside the hull, a cut's missing part, it was
  thought, beyond it. Fires above `CompletionPolicy.max_outside`, in place of the flag's own test.
- ``unwalled``: the same share, leaving out the points beyond a wall of the model that holds
  scanned points (at least ``--wall-points`` within 0.3 m of its plane, over its span, below its
  top): a scanned wall says the building ends there. Fires above ``max_outside``.
- ``asymmetry``: for the model's pairs of opposite sloped faces of like tilt (within 10 degrees)
  that meet at a horizontal ridge, 1 - the shorter run from the ridge over the longer; the
  largest. A crop along an eave shortens one slope. Fires above ``--asymmetry``.
- ``high_walls``: the share of the outer walls' top length where a sloped roof face rises away
  from the wall (a shed's high side, or a roof cut short) more than 1 m above the model's lowest
  eave. Fires above ``--high-walls``.

The table gives, per group of models, how many each signal fires on, on the first half (the one
the project's rules were tuned on) and on the held-out second half. The thresholds were set by
looking at both halves; nothing was kept. A signal worth a rule fires on the cut models
(flagged ``completion_extends`` and off, or unflagged and off) and not on the whole ones. Writes ``benchmarks/results/cut_signals.md`` and ``cut_signals.csv``.

None does (the table of 2026-12-25, 574 models): in place of the flag's test, ``outside_hull``
still fires on 4 of the 5 whole Building3D Ls (the network's clump spills past the hull) and drops
62 of the 88 five-view crops the flag marks rightly; ``unwalled`` clears the 10 whole synthetic
notches but none of the Building3D Ls (their scans hold no wall) and drops 36 of the 88. As a new
flag, ``high_walls`` would mark 14 of the 42 crops left off and unflagged, but also 7 of the 74
unflagged whole real buildings; ``asymmetry`` 2 of those 42 and 9 of the 74.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import incomplete  # noqa: E402
import rules  # noqa: E402
import tables  # noqa: E402

import o3d_building as ob  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
SIGNALS = ("outside_hull", "unwalled", "asymmetry", "high_walls")


def scans():
    """(group, half, case, points, truth volume or None): `rules.py`'s whole synthetic airborne
    scans and whole real ones (its halves), and the five-view real crops."""
    for half, name, points, volume in rules.synthetic_whole_scans(scans=("airborne",)):
        yield "synthetic_whole", half, name.removeprefix("airborne-"), points, volume
    for label, folder, pattern in (("city3d", "city3d", "*.ply"), ("building3d", "building3d/xyz", "*.xyz")):
        for half, path in rules._halves(sorted((rules.DATA / folder).glob(pattern))):
            yield f"{label}_whole", half, path.stem, np.asarray(ob.read_point_cloud(str(path)).points), None
    for label, _, stem, view, kept, _, _, volume, _ in incomplete.real_cases(10**6, views=5):
        family, half = label.rsplit("_", 1)
        yield f"{family}_crops", half, f"{stem}-{view}", kept, volume


def extent_points(cloud: np.ndarray, result, config):
    """The extent check's network points for a model and which lie outside its plan
    (`policy.extent_points`, on the check's own sample of the points and its model)."""
    from o3d_building.completion.network import default_model_path
    from o3d_building.completion.policy import extent_points, observed_sample
    from o3d_building.reconstruction.quality import open_plan

    observed = observed_sample(cloud, config.seed)
    model = str(default_model_path(config.completion_policy.airborne_model))
    predicted, outside = extent_points(observed, result.polygons, model, config)
    return observed, predicted, outside, open_plan(result.polygons)


def walls_of(polygons: list) -> list[tuple]:
    """The model's vertical faces: (outer ring, unit normal, unit plan direction along it)."""
    out = []
    for polygon in polygons:
        normal = polygon.normal
        if abs(normal[2]) <= 0.05:
            out.append((polygon.outer, normal, np.array([-normal[1], normal[0], 0.0])))
    return out


def wall_points(observed: np.ndarray, ring: np.ndarray, normal: np.ndarray, along: np.ndarray) -> int:
    """Scanned points within 0.3 m of a wall's plane, over its span, below its top by 0.3 m."""
    span = ring @ along
    s = observed @ along
    near = np.abs(observed @ normal - ring[0] @ normal) < 0.3
    return int(np.sum(near & (s >= span.min()) & (s <= span.max()) & (observed[:, 2] >= ring[:, 2].min() - 0.1)
                      & (observed[:, 2] <= ring[:, 2].max() - 0.3)))


def outside_shares(observed, predicted, outside, plan, polygons, margin: float, min_wall_points: int) -> tuple:
    """``outside_hull`` and ``unwalled`` (see the module docstring)."""
    import shapely

    if len(predicted) == 0:
        return 0.0, 0.0
    hull = plan.convex_hull.buffer(margin)
    beyond_hull = outside & ~shapely.contains_xy(hull, predicted[:, 0], predicted[:, 1])
    walls = walls_of(polygons)
    points = predicted[outside]
    if not walls or not len(points):
        return float(beyond_hull.mean()), float(outside.mean())
    nearest, walled = np.full(len(points), np.inf), np.zeros(len(points), dtype=bool)
    for ring, normal, along in walls:
        span = ring @ along
        gap = np.abs(points @ along - np.clip(points @ along, span.min(), span.max()))
        distance = np.hypot(np.abs(points @ normal - ring[0] @ normal), gap)
        closer = distance < nearest
        nearest[closer] = distance[closer]
        walled[closer] = wall_points(observed, ring, normal, along) >= min_wall_points
    return float(beyond_hull.mean()), float(np.sum(~walled) / len(predicted))


def _segment_distance(point: np.ndarray, ring: np.ndarray) -> float:
    """The distance from a 3-D point to a closed ring's nearest edge."""
    a, b = ring, np.roll(ring, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.linalg.norm(point - (a + t[:, None] * ab), axis=1)))


def asymmetry(polygons: list, tilt_tolerance: float = 10.0) -> float:
    """``asymmetry`` (see the module docstring); 0 for a roof with no such pair."""
    roofs = [p for p in polygons if 0.2 < p.normal[2] < 0.97]
    best = 0.0
    for i, first in enumerate(roofs):
        for second in roofs[i + 1:]:
            h1, h2 = first.normal[:2] / np.linalg.norm(first.normal[:2]), second.normal[:2] / np.linalg.norm(second.normal[:2])
            tilts = np.degrees(np.arccos([first.normal[2], second.normal[2]]))
            if h1 @ h2 > -0.9 or abs(tilts[0] - tilts[1]) > tilt_tolerance:
                continue
            close = np.linalg.norm(first.outer[:, None] - second.outer[None], axis=2) < 0.05
            shared = first.outer[np.unique(np.nonzero(close)[0])]
            if len(shared) < 2:
                continue
            pair = np.unravel_index(np.argmax(np.linalg.norm(shared[:, None, :2] - shared[None, :, :2], axis=2)),
                                    (len(shared), len(shared)))
            v1, v2 = shared[pair[0]], shared[pair[1]]
            length = np.linalg.norm(v2[:2] - v1[:2])
            top = max(first.outer[:, 2].max(), second.outer[:, 2].max())
            if length < 1.0 or abs(v2[2] - v1[2]) > 0.1 * length or v1[2] < top - 0.1:
                continue  # not a horizontal ridge along the top of both
            d = (v2[:2] - v1[:2]) / length
            offsets = [p.outer[:, :2] - v1[:2] for p in (first, second)]
            runs = [np.abs(d[0] * w[:, 1] - d[1] * w[:, 0]).max() for w in offsets]
            best = max(best, 1.0 - min(runs) / max(runs))
    return best


def high_walls(polygons: list, tilt_deg: float = 15.0) -> float:
    """``high_walls`` (see the module docstring)."""
    vertices = np.concatenate([p.outer for p in polygons])
    ground = vertices[:, 2].min()
    roofs = [p for p in polygons if p.normal[2] > 0.05]
    tops = []  # (kind, z, length) per outer wall's top edge under a roof face
    for ring, normal, _ in walls_of(polygons):
        if ring[:, 2].min() > ground + 0.3:
            continue  # a step between roof parts, not an outer wall
        plan_normal = normal[:2] / max(np.linalg.norm(normal[:2]), 1e-9)
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            length = np.linalg.norm(b[:2] - a[:2])
            if min(a[2], b[2]) < ground + 0.3 or length < 0.5 or abs(b[2] - a[2]) > 0.1 * length + 0.05:
                continue
            middle = (a + b) / 2
            roof = next((p for p in roofs if _segment_distance(middle, p.outer) < 0.05), None)
            if roof is None or roof.normal[2] >= np.cos(np.radians(tilt_deg)):
                continue
            facing = roof.normal[:2] / np.linalg.norm(roof.normal[:2]) @ plan_normal
            if abs(facing) > 0.5:
                tops.append(("eave" if facing > 0 else "high", middle[2], length))
    perimeter = sum(t[2] for t in tops)
    eaves = [t[1] for t in tops if t[0] == "eave"]
    lowest = min(eaves) if eaves else -np.inf
    high = sum(t[2] for t in tops if t[0] == "high" and t[1] > lowest + 1.0)
    return high / perimeter if perimeter > 0 else 0.0


def measure(group: str, half: str, case: str, points: np.ndarray, volume, args) -> dict | None:
    """One scan's default model, its flags and its four signals."""
    config = ob.ReconstructionConfig()
    try:
        result = ob.reconstruct(points, config, return_result=True)
    except ob.BuildingError:
        return None
    if not result.watertight:
        return None
    row = {"group": group, "half": half, "case": case, "flags": ";".join(sorted(result.flags)),
           "off": "" if volume is None else bool(abs(result.volume / volume - 1.0) > 0.05)}
    observed, predicted, outside, plan = extent_points(points, result, config)
    row["outside"] = float(outside.mean()) if len(outside) else 0.0
    row["outside_hull"], row["unwalled"] = outside_shares(observed, predicted, outside, plan, result.polygons,
                                                          config.completion_policy.outside_margin, args.wall_points)
    row["asymmetry"], row["high_walls"] = asymmetry(result.polygons), high_walls(result.polygons)
    return row


def fires(row: dict, signal: str, args) -> bool:
    threshold = {"outside_hull": args.max_outside, "unwalled": args.max_outside, "asymmetry": args.asymmetry,
                 "high_walls": args.high_walls}[signal]
    return row[signal] > threshold


def kind_of(row: dict) -> str:
    """The model's standing: what the flags say and, where a truth exists, whether it is off."""
    extends = "completion_extends" in row["flags"].split(";")
    off = {"": "", True: ", off", False: ", within 5%"}[row["off"]]
    if extends:
        return f"flagged completion_extends{off}"
    return f"{'unflagged' if not row['flags'] else 'flagged otherwise'}{off}"


def table(rows: list, args) -> list[str]:
    groups = {}
    for row in rows:
        groups.setdefault((row["group"], kind_of(row)), []).append(row)
    out = ["| models | standing | count (first / second half) | " + " | ".join(SIGNALS) + " |",
           "|---|---|---|" + "---|" * len(SIGNALS)]
    for (group, standing), members in sorted(groups.items()):
        halves = [[r for r in members if r["half"] == half] for half in ("first", "second")]
        cells = [" / ".join(str(sum(fires(r, s, args) for r in part)) for part in halves) for s in SIGNALS]
        out.append(f"| {group} | {standing} | {len(halves[0])} / {len(halves[1])} | " + " | ".join(cells) + " |")
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--max-outside", type=float, default=ob.CompletionPolicy.max_outside)
    parser.add_argument("--wall-points", type=int, default=3)
    parser.add_argument("--asymmetry", type=float, default=0.3)
    parser.add_argument("--high-walls", type=float, default=0.1)
    args = parser.parse_args(argv)
    import warnings

    warnings.simplefilter("ignore", ob.DoubtfulModelWarning)
    start = time.perf_counter()
    rows = [row for row in (measure(*scan, args) for scan in scans()) if row is not None]
    seconds = time.perf_counter() - start
    keys = ["group", "half", "case", "flags", "off", "outside", *SIGNALS]
    tables.write_csv(RESULTS / "cut_signals.csv", rows, keys)
    command = "python benchmarks/cut_signals.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip()
    lines = [f"# Signals of a cut building ({time.strftime('%Y-%m-%d')}, {tables.commit()})", "",
             f"Command: `{command}`; {len(rows)} closed default models, {seconds:.0f} s. Each cell: the models "
             f"of that group and standing the signal fires on (outside_hull, unwalled above {args.max_outside}; "
             f"asymmetry above {args.asymmetry}; high_walls above {args.high_walls}; walls with at least "
             f"{args.wall_points} scanned points count as scanned). The module docstring defines each signal; "
             "per-model values in `cut_signals.csv`.", "", *table(rows, args), ""]
    (RESULTS / "cut_signals.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
