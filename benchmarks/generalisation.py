"""Completion on scans the project was never tuned on (issue 41's measure).

    python benchmarks/generalisation.py                        # houses x 3 patterns, real crops
    python benchmarks/generalisation.py --seeds 3 --real 6 --views 2

Two families, apart from `benchmarks/incomplete.py`'s own generator's test seeds:

- ``houses``: `benchmarks/houses.py`'s houses (box, shed, gable, hip; a generator that shares no
  code with `o3d_building.synthetic`, on which every model was trained and every policy
  constant tuned), floors never scanned; patterns ``crop25`` (PF-Net's viewpoint crop, a
  viewpoint drawn by the seed), ``roof`` (every roof face unseen) and ``wall`` (a long wall
  unseen). Truth: the house itself.
- ``real``: the City3D and Building3D airborne scans of `../shared/data`, 25% viewpoint crops
  from PF-Net's first ``--views`` viewpoints; truth: the uncropped scan's model (as in
  `incomplete.real_cases`). The first half of each set is the tuning half (policy constants and
  `cpu_roof` were fitted on it), the second is held out.

Rows (`incomplete._run`), and, for each candidate network of `CANDIDATES` that is exported
(`training/config.py`'s ``cpu_general``, two seeds, and ``cpu_general_1024``, for every scan), ``auto_<name>``
(auto with it), ``cut_<name>`` (auto with it as `CompletionPolicy.airborne_model`: the network that
completes an airborne scan whose outline looks cut, and that the extent check asks; the table's
rows were run with the check left on ``cpu_roof``, through a field since removed, so only their
flags, not their volumes, would differ run again), ``door_<name>``
(its points through ``predicted=``, always) and ``net_<name>``
(its points' distances), run when named in ``--rows``: ``plain`` (``complete=False``), ``auto`` (the default), ``true``
(``complete=True``), ``oracle256`` (256 of the true missing points through ``predicted=``), and
``plain_footprint`` / ``auto_footprint``: plain and auto given the truth's plan as the footprint
(the union of its triangles' shadows; with a footprint, completion may add roof, never take away
what the footprint shows), ``auto_shrinking`` (auto with `CompletionPolicy.max_shrink` off: a
completion may shrink the model) and ``auto_shrinking_footprint``: auto with a footprint and
`CompletionPolicy.max_shrink` off; ``plain_own_walls_footprint`` /
``auto_own_walls_footprint``: with the footprint, the model left on its own outline
(``ReconstructionConfig(on_footprint=None)``) instead of put on the footprint. Real crops from PF-Net's viewpoints past the first
`TUNING_VIEWS` (``--first-view``) are the pattern ``crop25_other_views``: no rule was chosen on
them.
Columns per (family, half, pattern): cases; within 5% of the true volume; silently wrong (closed,
more than 5% off, no flag); worse than plain (|volume error| more than 0.01 above plain's, with
the same footprint or none, a model that is not closed counting as 1). And the network's own points (``net``: the model the
default path would use, `CompletionPolicy.model_for`'s choice, one draw): their p90 distance to
the true surface over the building's radius, and the missing region's mean distance to the nearest
point after completion over before. Writes ``benchmarks/results/generalisation.md`` and ``.csv``. The table there was built by these
runs, each adding its rows to the CSV: the defaults (houses, and real crops from the first two
viewpoints); ``--no-houses --views 5 --first-view 2 --rows plain auto auto_shrinking true plain_footprint
auto_footprint auto_shrinking_footprint plain_own_walls_footprint auto_own_walls_footprint --append`` (the other viewpoints); ``--rows auto_general
door_general net_general --append`` and the same with ``--no-houses --views 5 --first-view 2``
(and again for ``general_seed1`` and ``general_1024``); the same two with ``--rows door_mirror door_mirror_across
--append`` (``door_mirror``: `completion.symmetry.mirror_missing`'s points through ``predicted=``,
always; ``_across``: with its plane across the length too); ``--rows cut_general cut_general_seed1
--append`` and the same with ``--no-houses --views 5 --first-view 2``; ``--rows net_door net_snapped
--append`` and the same with ``--no-houses --views 5 --first-view 2`` (``net_door``: the default
path's network's points as the predicted-points door gives them to the reconstruction,
`predicted.predicted_support` on the scan's own planes: kept, snapped onto the observed planes they
continue, densified into patches; ``net_snapped``: only the kept points that snapped, where they
snapped; structure at inference, issue 41 item 4); then ``--table-only``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

import houses  # noqa: E402
import incomplete  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building import synthetic  # noqa: E402
from o3d_building.completion.symmetry import SymmetryConfig, mirror_missing  # noqa: E402
from o3d_building.completion.network import (AIRBORNE_MODEL, DEFAULT_MODEL, CompletionModel,  # noqa: E402
                                             farthest_point_sample, predict_missing)
from o3d_building.geometry.evaluate import sample_mesh  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
OFFSET = (5e5, 6.5e6, 30.0)
SEED0 = 7_000_000
PATTERNS = ("crop25", "roof", "wall")
ROWS = ("plain", "auto", "auto_shrinking", "true", "oracle256", "plain_footprint", "auto_footprint", "auto_shrinking_footprint",
        "plain_own_walls_footprint", "auto_own_walls_footprint")
# Candidate networks (`training/config.py` cpu_general, two training seeds, and
# cpu_general_1024, its 1024-point input), each for every
# scan, airborne or not, run where exported: auto_<name>, door_<name> and net_<name>.
CANDIDATES = {"general": "ablations/cpu_general.onnx", "general_seed1": "ablations/cpu_general_seed1.onnx",
              "general_1024": "ablations/cpu_general_1024.onnx"}
GENERAL_ROWS = tuple(f"{kind}_{name}" for name in CANDIDATES for kind in ("auto", "cut", "door", "net"))
# Points from the scan's own mirror symmetry (`completion.symmetry`) through ``predicted=``, always.
MIRROR_ROWS = ("door_mirror", "door_mirror_across")
# The default path's network points as the predicted-points door makes them (`door_points`).
DOOR_NET_ROWS = ("net_door", "net_snapped")
# PF-Net's viewpoints the policy's footprint rule was chosen on (`CompletionPolicy.max_shrink`).
TUNING_VIEWS = 2


def house_cases(seeds: int, patterns=PATTERNS):
    """(family, half, pattern, kind, seed, kept, removed, truth mesh, volume, faces) of the houses;
    every house is held out (none was ever trained or tuned on)."""
    for k, roof in enumerate(houses.ROOFS):
        for i in range(seeds):
            seed = SEED0 + 100 * k + i
            house = houses.make_house(roof, seed, OFFSET)
            points, normals, face = houses.scan_house(house, seed)
            for pattern in patterns:
                if pattern == "crop25":
                    scan = synthetic.Scan(points, normals, face)
                    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=seed)
                    kept, removed = kept.points, removed.points
                else:
                    kept, removed = houses.remove_pattern(house, points, face, pattern, seed)
                yield ("houses", "held_out", pattern, roof, seed, kept, removed, (house.vertices, house.triangles),
                       house.volume, house.n_polygons)


def real_crop_cases(per_half: int, views: int, first_view: int = 0):
    """The real crops; those from viewpoints from `TUNING_VIEWS` on are the pattern
    ``crop25_other_views`` (no rule was chosen on them)."""
    for case in incomplete.real_cases(per_half, views, first_view):
        label, pattern, kind, view, *rest = case
        family, half = label.rsplit("_", 1)
        pattern = pattern if views == 1 or view < TUNING_VIEWS else f"{pattern}_other_views"
        yield (family, "tuning" if half == "first" else "held_out", pattern, kind, view, *rest)


def truth_footprint(truth_mesh):
    """The plan of a closed truth mesh: the union of its triangles' shadows (shapely)."""
    import shapely

    vertices, triangles = np.asarray(truth_mesh[0]), np.asarray(truth_mesh[1])
    shadows = shapely.polygons(vertices[triangles][:, :, :2])
    return shapely.union_all(shadows[shapely.area(shadows) > 1e-9]).buffer(0)


def _row_args(name: str, removed: np.ndarray, seed: int, truth_mesh, models: dict | None = None, kept=None) -> dict:
    if name.endswith("_footprint"):
        return {**_row_args(name[:-len("_footprint")], removed, seed, truth_mesh, models, kept),
                "footprint": truth_footprint(truth_mesh)}
    if name in MIRROR_ROWS:
        return {"predicted": mirror_missing(kept, SymmetryConfig(across_length=name.endswith("_across")), seed=seed)}
    kind, _, candidate = name.partition("_")
    if candidate in CANDIDATES and kind == "cut":  # the default path, the candidate completing cut outlines
        return {"auto": "default", "policy": ob.CompletionPolicy(airborne_model=CANDIDATES[candidate])}
    if candidate in CANDIDATES:
        return {{"auto": "auto", "door": "model"}[kind]: models[candidate]}
    if name == "plain":
        return {}
    if name.endswith("_own_walls"):  # the model on its own outline, not put on the footprint
        return {**_row_args(name[:-len("_own_walls")], removed, seed, truth_mesh, models, kept), "changes": {"on_footprint": None}}
    if name == "auto":
        return {"auto": "default"}
    if name == "auto_shrinking":
        return {"auto": "default", "policy": ob.CompletionPolicy(max_shrink=None)}
    if name == "true":
        return {"always": True}
    if name == "oracle256":
        return {"predicted": removed[farthest_point_sample(removed, 256, seed)]}
    raise ValueError(name)


def network_points(kept: np.ndarray, airborne: bool, models: dict) -> np.ndarray:
    """The points the default path's network gives this scan (one draw, seed 0)."""
    return predict_missing(kept, models["roof" if airborne else "mix"], seed=0)


def prediction_quality(kept, removed, predicted, truth_mesh) -> dict:
    """p90 distance of ``predicted`` to the truth's surface over the truth's radius, and the
    removed points' mean distance to the nearest scan point with ``predicted`` over without."""
    vertices = np.asarray(truth_mesh[0])
    surface = sample_mesh(vertices, np.asarray(truth_mesh[1]), 40000, 0)
    radius = float(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1).max())
    p90 = float(np.percentile(cKDTree(surface).query(predicted)[0], 90)) / radius
    before = cKDTree(kept).query(removed)[0].mean()
    after = cKDTree(np.r_[kept, predicted]).query(removed)[0].mean()
    return {"p90_over_r": p90, "missing_ratio": float(after / before)}


def door_points(kept: np.ndarray, predicted: np.ndarray) -> dict:
    """The network's points as `predicted.predicted_support` makes them on the scan's own
    prepared planes (the default config), in the scan's frame: ``net_door``, the support the
    reconstruction is given (the kept predictions densified into patches, snapped onto the
    observed planes they continue); ``net_snapped``, only the kept predictions that snapped."""
    from o3d_building.reconstruction.predicted import predicted_support
    from o3d_building.reconstruction.steps import prepare

    config = ob.ReconstructionConfig()
    prepared = prepare(kept, config)
    support = predicted_support(prepared.frame.to_local(predicted), prepared.points, prepared.spacing, prepared.planes,
                                config.predicted, seed=config.seed)
    return {"net_door": prepared.frame.to_world(support.points),
            "net_snapped": prepared.frame.to_world(support.centres[support.centre_plane >= 0])}


def run_case(case, models: dict, rows=ROWS) -> list[dict]:
    family, half, pattern, kind, seed, kept, removed, truth_mesh, volume, faces = case
    out = []
    for name in (r for r in rows if not r.startswith("net")):
        result = incomplete._run(kept, truth_mesh, volume, faces, **_row_args(name, removed, seed, truth_mesh, models, kept))
        out.append({"family": family, "half": half, "pattern": pattern, "kind": kind, "seed": seed, "row": name, **result})
    nets = {"net": network_points(kept, family != "houses", models)}
    nets.update({f"net_{name}": predict_missing(kept, models[name], seed=0) for name in CANDIDATES if name in models})
    if any(name in rows for name in DOOR_NET_ROWS):
        nets.update(door_points(kept, nets["net"]))
    for name, points in nets.items():
        if name in rows or name == "net":
            # No point kept (the door can drop them all) adds nothing: the hole stays as far.
            quality = (prediction_quality(kept, removed, points, truth_mesh) if len(points)
                       else {"p90_over_r": float("nan"), "missing_ratio": 1.0})
            out.append({"family": family, "half": half, "pattern": pattern, "kind": kind, "seed": seed, "row": name, **quality})
    return out


def _error(row: dict) -> float:
    """|volume error|, a model that is not closed counting as 1."""
    return min(abs(row["volume_error"]), 1.0) if row.get("closed") and row.get("volume_error") not in (None, "") else 1.0


def summarise(rows: list[dict]) -> list[dict]:
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["family"], row["half"], row["pattern"]), []).append(row)
    table = []
    for (family, half, pattern), items in sorted(groups.items()):
        # Seeds as text: rows read back from the CSV and rows just run must meet.
        plains = {base: {(r["kind"], str(r["seed"])): _error(r) for r in items if r["row"] == base}
                  for base in ("plain", "plain_footprint")}
        for name in ROWS + tuple(r for r in GENERAL_ROWS if not r.startswith("net")):
            got = [r for r in items if r["row"] == name]
            if not got:
                continue
            # A footprint row is measured against plain with the same footprint.
            plain = plains["plain_footprint" if name.endswith("_footprint") else "plain"]
            table.append({"family": family, "half": half, "pattern": pattern, "row": name, "n": len(got),
                          "within_5pct": sum(_error(r) <= 0.05 for r in got),
                          "silently_wrong": sum(bool(r["closed"]) and _error(r) > 0.05 and r.get("flags") == "none" for r in got),
                          "worse_than_plain": sum(_error(r) > plain[(r["kind"], str(r["seed"]))] + 0.01 for r in got
                                                  if (r["kind"], str(r["seed"])) in plain)})
        for name in ("net", *DOOR_NET_ROWS, *(r for r in GENERAL_ROWS if r.startswith("net"))):
            net = [r for r in items if r["row"] == name]
            if net:
                table.append({"family": family, "half": half, "pattern": pattern, "row": name, "n": len(net),
                              "p90_over_r": _median_of_finite([r["p90_over_r"] for r in net]),
                              "missing_ratio": float(np.median([r["missing_ratio"] for r in net]))})
    return table


def _median_of_finite(values) -> float:
    """The median of the finite values (NaN where none is)."""
    finite = [float(v) for v in values if v not in (None, "") and np.isfinite(float(v))]
    return float(np.median(finite)) if finite else float("nan")


def write(rows: list[dict], argv) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    keys = ["family", "half", "pattern", "kind", "seed", "row", "closed", "volume_error", "flags", "completion", "error",
            "seconds", "p90_over_r", "missing_ratio"]
    tables.write_csv(RESULTS / "generalisation.csv", rows, keys)
    commit = tables.commit()
    lines = [f"# Completion on scans never tuned on ({time.strftime('%Y-%m-%d')}, {commit})", "",
             f"Command: `{' '.join(['python benchmarks/generalisation.py', *(argv if argv is not None else sys.argv[1:])])}`"
             + (" (the cases it did not run were run earlier: `git log` on the csv)" if "--append" in (argv or sys.argv) else "") + ". "
             "Per-case rows in `generalisation.csv`; the module docstring says what each column means. "
             "`tuning`: the half the policy constants and the airborne network were fitted on; `held_out`: the rest "
             "(every house is held out).", "",
             "| family | half | pattern | row | cases | within 5% | silently wrong | worse than plain |", "|---|---|---|---|---|---|---|---|"]
    summary = summarise(rows)
    for s in summary:
        if not s["row"].startswith("net"):
            lines.append(f"| {s['family']} | {s['half']} | {s['pattern']} | {s['row']} | {s['n']} | {s['within_5pct']} | "
                         f"{s['silently_wrong']} | {s['worse_than_plain']} |")
    lines += ["", "The networks' points (one draw), medians over cases: `net`, the default path's network; `net_door`, "
              "its points as the predicted-points door gives them to the reconstruction (patches, snapped onto the observed "
              "planes they continue); `net_snapped`, only its kept points that snapped; `net_<name>`, "
              f"the candidate of `CANDIDATES` ({', '.join(f'{k}: models/{v}' for k, v in CANDIDATES.items())}) where it was run:", "",
              "| family | half | pattern | network | cases | p90 distance to the surface / r | missing-region distance after / before |",
              "|---|---|---|---|---|---|---|"]
    lines += [f"| {s['family']} | {s['half']} | {s['pattern']} | {s['row']} | {s['n']} | {s['p90_over_r']:.3f} | {s['missing_ratio']:.2f} |"
              for s in summary if s["row"].startswith("net")]
    (RESULTS / "generalisation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="houses of each roof")
    parser.add_argument("--real", type=int, default=6, help="real scans from each half of City3D and Building3D (0: none)")
    parser.add_argument("--views", type=int, default=2, help="PF-Net viewpoints a real building is cropped from")
    parser.add_argument("--first-view", type=int, default=0, help="the first of PF-Net's viewpoints to crop real buildings from")
    parser.add_argument("--patterns", nargs="+", default=list(PATTERNS), help="the houses' patterns")
    parser.add_argument("--houses", action=argparse.BooleanOptionalAction, default=True, help="run the houses")
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS + GENERAL_ROWS + MIRROR_ROWS + DOOR_NET_ROWS),
                        help="the rows to run")
    parser.add_argument("--table-only", action="store_true", help="run nothing: rewrite the table from generalisation.csv")
    parser.add_argument("--append", action="store_true",
                        help="keep the other cases of an existing generalisation.csv (a re-run replaces its own)")
    args = parser.parse_args(argv)
    if args.table_only:
        write([_typed(r) for r in csv.DictReader(open(RESULTS / "generalisation.csv"))], argv)
        return
    root = ROOT / "models"
    models = {"mix": CompletionModel.load(root / DEFAULT_MODEL), "roof": CompletionModel.load(root / AIRBORNE_MODEL)}
    models.update({name: CompletionModel.load(root / path) for name, path in CANDIDATES.items() if (root / path).exists()})
    cases = list(house_cases(args.seeds, args.patterns)) if args.houses else []
    if args.real and incomplete.SHARED.exists():
        cases += list(real_crop_cases(args.real, args.views, args.first_view))
    rows = []
    for case in cases:
        got = run_case(case, models, args.rows)
        rows += got
        print(*case[:5], " ".join(f"{r['row']}:{r.get('volume_error', float('nan')):+.3f}" for r in got[:-1]), flush=True)
    if args.append and (RESULTS / "generalisation.csv").exists():
        done = {_key(r) for r in rows}
        rows = [_typed(r) for r in csv.DictReader(open(RESULTS / "generalisation.csv")) if _key(r) not in done] + rows
    write(rows, argv)


def _key(row: dict) -> tuple:
    return tuple(str(row[k]) for k in ("family", "half", "pattern", "kind", "seed", "row"))


def _typed(row: dict) -> dict:
    """A CSV row back to the types `summarise` reads."""
    out = {k: v for k, v in row.items() if v != ""}
    out["closed"] = row.get("closed") == "True"
    for key in ("volume_error", "p90_over_r", "missing_ratio", "seconds"):
        if key in out:
            out[key] = float(out[key])
    return out


if __name__ == "__main__":
    main()
