"""The ledger of rules, measured: each rule switched off by config, one row each, against the
defaults, on four kinds of scan and on both halves of each.

    python benchmarks/rules.py                         # every rule (about 25 minutes on 2 cores)
    python benchmarks/rules.py --rules sliver dropped_roof --workers 2
    python benchmarks/rules.py --try cost:select.sliver_cost=1e9 door:complete=True,predicted.trusted_scatter=0.0

``--try NAME:ASSIGNMENTS`` measures a guard that has no row of its own (before removing it, say):
its row switches the config as asked (``stage.field=value`` or ``field=value``, comma-separated,
values as Python literals), against the defaults (against ``complete=True`` where it sets that),
on the same cases. Those rows go to ``benchmarks/results/rules_tried.md`` and, case by case with
the defaults' rows, ``rules_tried.csv`` (both rewritten), not to the ledger's files.

Scans (a case each; ``first`` is the half the rules were tuned on, ``second`` is held out):
- ``synthetic_whole``: every synthetic kind, complete scans (20 000 points, 2 cm noise) and
  airborne scans (8 000 points, walls at 2%), seeds 0-1 (first) and 2-3 (second); truth: the
  building;
- ``real_whole``: City3D and Building3D, the first and the second half of each in file order;
  no truth, so measured by the RMS of the points to the model;
- ``synthetic_incomplete``: every kind x `incomplete.PATTERNS`, the kind's first test seed
  (first) and its second (second), as `incomplete.py` draws them; truth: the building;
- ``real_crops``: every City3D and Building3D building cropped by 25% from the top viewpoint;
  truth: the whole scan's model (as `incomplete.py`);
- ``real_whole_footprint``: the ``real_whole`` scans given a footprint, the plan of the whole
  scan's default model (as a cadastre's outline would be given); no truth, measured by the RMS.

Against the default model of the same case (with ``complete=True`` for the rules of the
``predicted=`` door, which act on a completion's points: the row ``always_complete``), a rule's
model is ``moved`` when its faces, volume
(by more than 0.1%), closedness or flags differ; ``better`` / ``worse`` when its volume error
against the truth changes by more than a point (real whole: its RMS by more than 1%), or it is
usable where the other is not. Writes ``benchmarks/results/rules.md`` (the tables) and
``rules.csv`` (a row a case and rule). The flags table measures each quality flag of the default
models: how many models it marks, and how many of those are off (more than 5% in volume where a
truth exists) against the unmarked ones.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building import synthetic  # noqa: E402

import incomplete  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"

#: Each rule: the failure it fixes, and the config that switches it off (stage -> field -> value).
RULES = {
    "sliver": ("a sliver face kept by a hair (`SelectConfig.sliver_width`)", {"select": {"sliver_width": None}}),
    "dropped_roof": ("a detected roof part left out of a closed model (`SearchConfig.dropped_roof`)",
                     {"search": {"dropped_roof": None}}),
    "roof_only_weights": ("higher or lower roof parts left open on an airborne scan (`roof_only_weights`)",
                          {"roof_only_weights": None}),
    "cut_outlines": ("an airborne crop explained as a smaller building (`CompletionPolicy.complete_cut_outlines`)",
                     {"completion_policy": {"complete_cut_outlines": False}}),
    "check_extent": ("an airborne crop's missing part left unflagged (`CompletionPolicy.check_extent`)",
                     {"completion_policy": {"check_extent": False}}),
    "max_shrink": ("a completion that shrinks the model it completes, kept (`CompletionPolicy.max_shrink`)",
                   {"completion_policy": {"max_shrink": None}}),
    # Off means on here: the rule is that a roof nothing showed is not completed for that alone.
    "keep_unseen_cap": ("a flat roof the scan never saw given a network's sloped roof (`CompletionPolicy.complete_unseen_roof`)",
                        {"completion_policy": {"complete_unseen_roof": True}}),
    # The door's rules act on a completion's points: measured with `complete=True` against it.
    "shown_roof_band": ("a network's roof points against the roof the walls show (`PredictedConfig.shown_roof_band`)",
                        {"complete": True, "predicted": {"shown_roof_band": None}}),
    "roofless_walls": ("a network's scattered wall under a roof seen whole (`PredictedConfig.roofless_margin`)",
                       {"complete": True, "predicted": {"roofless_margin": None}}),
    "snap": ("predictions off the observed planes they continue (`PredictedConfig.snap_distance`)",
             {"complete": True, "predicted": {"snap_distance": 0.0}}),
    "footprint_hole_only": ("a whole building given its footprint completed for the roof details its model leaves out "
                            "(`CompletionPolicy.footprint_hole_only`)", {"completion_policy": {"footprint_hole_only": False}}),
    "completion": ("holes left open (`complete=\"auto\"`; off: `complete=False`)", {"complete": False}),
}


#: The reference a rule is measured against: the defaults, or ``complete=True`` for the door's rules.
ALWAYS = "always_complete"


def reference(rule: str) -> str:
    return ALWAYS if RULES[rule][1].get("complete") is True else "default"


def switched(config, changes: dict):
    """``config`` with ``changes`` (a field -> value, or a stage -> {field: value}, nested)
    applied."""
    values = {}
    for name, value in changes.items():
        values[name] = switched(getattr(config, name), value) if isinstance(value, dict) else value
    return replace(config, **values)


def _halves(files: list) -> list:
    half = len(files) // 2
    return [("first" if k < half else "second", path) for k, path in enumerate(files)]


def whole_plan(points: np.ndarray):
    """The plan (shapely) of a whole scan's default model (`quality.plan_footprint` of its
    `quality.footprint_faces`); None where it has no closed model."""
    from o3d_building.reconstruction.quality import footprint_faces, plan_footprint

    try:
        result = ob.reconstruct(points, return_result=True)
    except ob.BuildingError:
        return None
    if not result.watertight:
        return None
    return plan_footprint([p.outer[:, :2] for p in footprint_faces(result.polygons)])


def synthetic_whole_scans(scans=("complete", "airborne")):
    """The ``synthetic_whole`` scans: (half, name, points, true volume) for every kind, seeds
    0-1 (first) and 2-3 (second), each scanned as ``scans`` says (complete, airborne)."""
    for kind in synthetic.KINDS:
        for seed in range(4):
            building = synthetic.make_building(kind, seed=seed)
            half = "first" if seed < 2 else "second"
            for scan in scans:
                cloud = (synthetic.sample_surface(building, 20000, seed=seed, noise=0.02) if scan == "complete"
                         else synthetic.scan_airborne(building, 8000, seed=seed, noise=0.03, wall_density=0.02))
                yield half, f"{scan}-{kind}-{seed}", cloud.points, building.volume


def cases() -> list:
    """Every case: (set, half, name, points, truth volume or None, footprint or None)."""
    out = [("synthetic_whole", half, name, points, volume, None) for half, name, points, volume in synthetic_whole_scans()]
    for label, folder, pattern in (("city3d", "city3d", "*.ply"), ("building3d", "building3d/xyz", "*.xyz")):
        for half, path in _halves(sorted((DATA / folder).glob(pattern))):
            points = np.asarray(ob.read_point_cloud(str(path)).points)
            out.append(("real_whole", half, f"{label}-{path.stem}", points, None, None))
            plan = whole_plan(points)
            if plan is not None:
                out.append(("real_whole_footprint", half, f"{label}-{path.stem}", points, None, plan))
    for case in incomplete.synthetic_cases(synthetic.KINDS, incomplete.PATTERNS, 2):
        _, pattern, kind, seed, kept, _, _, volume, _ = case
        half = "first" if (seed - incomplete.SEED0) % 100 == 0 else "second"
        out.append(("synthetic_incomplete", half, f"{pattern}-{kind}-{seed}", kept, volume, None))
    if DATA.exists():
        for case in incomplete.real_cases(10**6, views=1):
            label, _, stem, _, kept, _, _, volume, _ = case
            set_, half = label.rsplit("_", 1)
            out.append(("real_crops", half, f"{set_}-{stem}", kept, volume, None))
    return out


def run_case(job) -> dict:
    """One case under one rule switched off (``rule`` None: the defaults)."""
    set_, half, name, points, truth_volume, footprint, rule = job
    config = ob.ReconstructionConfig()
    if rule == ALWAYS:
        config = replace(config, complete=True)
    elif rule is not None:
        config = switched(config, RULES[rule][1])
    row = {"set": set_, "half": half, "case": name, "rule": rule or "default"}
    try:
        result = ob.reconstruct(points, config, return_result=True, footprint=footprint)
    except ob.BuildingError as error:
        return {**row, "usable": False, "error": type(error).__name__}
    row.update(usable=result.usable, faces=len(result.polygons), volume=result.volume if result.watertight else float("nan"),
               rms=result.fit.rms, flags=";".join(sorted(result.flags)), error="")
    if truth_volume is not None and result.watertight:
        row["volume_error"] = result.volume / truth_volume - 1.0
    return row


def _typed(row: dict) -> dict:
    """A rules.csv row with its numbers and flags read back."""
    out = dict(row)
    out["usable"] = row["usable"] == "True"
    for key in ("volume", "volume_error", "rms"):
        if row.get(key) not in (None, ""):
            out[key] = float(row[key])
        else:
            out.pop(key, None)
    if row.get("faces") not in (None, ""):
        out["faces"] = int(row["faces"])
    out["flags"] = row.get("flags") or ""
    return out


def _error(row: dict) -> float:
    """|volume error|, 1 for no usable model."""
    return abs(row["volume_error"]) if row.get("usable") and "volume_error" in row else 1.0


def verdict(base: dict, other: dict) -> str:
    """``same``, ``moved``, ``better`` or ``worse`` (see the module docstring)."""
    if base.get("usable") != other.get("usable"):
        return "better" if other.get("usable") else "worse"
    if not base.get("usable"):
        return "same"
    same = (base["faces"] == other["faces"] and base.get("flags", "") == other.get("flags", "")
            and abs(other["volume"] / base["volume"] - 1.0) <= 1e-3)
    if same:
        return "same"
    if "volume_error" in base:
        change = _error(other) - _error(base)
    else:
        change = (other["rms"] - base["rms"]) / max(base["rms"], 1e-9) if np.isfinite(base["rms"]) else 0.0
    return "better" if change < -0.01 else "worse" if change > 0.01 else "moved"


def rule_table(rows: list, rules: list) -> list[str]:
    bases = {name: {(r["set"], r["case"]): r for r in rows if r["rule"] == name} for name in ("default", ALWAYS)}
    lines = ["| rule | what it fixes | set | half | cases | moved | better | worse | within 5% (default -> off) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for rule in rules:
        mine = [r for r in rows if r["rule"] == rule]
        base = bases[reference(rule)]
        for set_ in ("synthetic_whole", "real_whole", "synthetic_incomplete", "real_crops", "real_whole_footprint"):
            for half in ("first", "second"):
                part = [r for r in mine if r["set"] == set_ and r["half"] == half]
                if not part:
                    continue
                verdicts = [verdict(base[(r["set"], r["case"])], r) for r in part]
                within = ("-" if set_.startswith("real_whole") else
                          f"{sum(_error(base[(r['set'], r['case'])]) <= 0.05 for r in part)} -> {sum(_error(r) <= 0.05 for r in part)}")
                lines.append(f"| {rule} | {RULES[rule][0]} | {set_} | {half} | {len(part)} | "
                             f"{sum(v != 'same' for v in verdicts)} | {verdicts.count('better')} | {verdicts.count('worse')} | {within} |")
    return lines


def _flag_counts(rows: list, set_: str = "real_whole") -> tuple[int, int, int, int]:
    """Over one config's rows: (flagged usable models with a truth that are more than 5% off in
    volume, flagged usable models with a truth, ``set_``'s models flagged or unusable, ``set_``'s
    models)."""
    flagged = [r for r in rows if r.get("usable") and "volume_error" in r and r["flags"]]
    part = [r for r in rows if r["set"] == set_]
    return (sum(_error(r) > 0.05 for r in flagged), len(flagged),
            sum(bool(r.get("flags")) or not r.get("usable") for r in part), len(part))


def flag_summary(rows: list) -> list[str]:
    """Issue 43's two measures of the flags, over the default models: of the flagged models with
    a truth, how many are off (more than 5% in volume, or not usable); and how many of the
    shared real scans' models carry a flag, without and with their footprint."""
    default = [r for r in rows if r["rule"] == "default"]
    off, judged = _flag_counts(default)[:2]
    lines = [f"Flagged default models with a truth (synthetic whole and incomplete, real crops): {off} of "
             f"{judged} off ({off / max(judged, 1):.0%})."]
    for set_ in ("real_whole", "real_whole_footprint"):
        flagged, n = _flag_counts(default, set_)[2:]
        lines.append(f"{set_}: {flagged} of {n} models flagged or unusable ({flagged / max(n, 1):.0%}).")
    return [" ".join(lines)]


def flag_table(rows: list) -> list[str]:
    """Each flag of the default models that have a truth: models it marks, of them off by more
    than 5% in volume; and the unmarked models off."""
    judged = [r for r in rows if r["rule"] == "default" and r.get("usable") and "volume_error" in r]
    flags = sorted({f for r in judged for f in r["flags"].split(";") if f})
    lines = ["| flag | set | marked | of them off | unmarked off |", "|---|---|---|---|---|"]
    for flag in flags:
        for set_ in ("synthetic_whole", "synthetic_incomplete", "real_crops"):
            part = [r for r in judged if r["set"] == set_]
            marked = [r for r in part if flag in r["flags"].split(";")]
            if not marked:
                continue
            clean = [r for r in part if not r["flags"]]
            lines.append(f"| {flag} | {set_} | {len(marked)} of {len(part)} | {sum(_error(r) > 0.05 for r in marked)} | "
                         f"{sum(_error(r) > 0.05 for r in clean)} of {len(clean)} |")
    return lines


def alone_table(rows: list) -> list[str]:
    """Each flag over every default model (all five sets): the models it marks, and those it
    marks alone. A flag never alone changes no model's standing (flagged or not): the others
    already mark what it marks."""
    marked = [r["flags"].split(";") for r in rows if r["rule"] == "default" and r.get("usable") and r["flags"]]
    flags = sorted({f for fl in marked for f in fl})
    return ["| flag | marked | alone |", "|---|---|---|",
            *(f"| {flag} | {sum(flag in fl for fl in marked)} | {sum(fl == [flag] for fl in marked)} |" for flag in flags)]


def tried_flags(rows: list, names: list) -> list[str]:
    """The flags' two measures (`flag_summary`) and the silently wrong models (closed, more than 5%
    off, no flag) of the defaults and of each config in ``names``, taken as the defaults."""
    lines = ["The flags under each config: flagged models with a truth that are off (synthetic whole and incomplete, "
             "real crops), models silently wrong (closed, more than 5% off, no flag), real whole models flagged.", "",
             "| config | flagged with a truth: off | silently wrong: synthetic incomplete | real crops | real whole flagged |",
             "|---|---|---|---|---|"]
    for name in ["default", *names]:
        mine = [r for r in rows if r["rule"] == name]
        silent = {s: sum(_error(r) > 0.05 for r in mine if r["set"] == s and r.get("usable") and "volume_error" in r
                         and not r["flags"]) for s in ("synthetic_incomplete", "real_crops")}
        off, flagged, whole_flagged, whole = _flag_counts(mine)
        lines.append(f"| {name} | {off} of {flagged} ({off / max(flagged, 1):.0%}) | {silent['synthetic_incomplete']} | "
                     f"{silent['real_crops']} | {whole_flagged} of {whole} |")
    return lines


def parse_try(item: str) -> tuple[str, dict]:
    """``NAME:stage.field=value,...`` (``stage.substage.field`` too) -> (NAME, the changes
    `switched` applies)."""
    import ast

    name, _, assignments = item.partition(":")
    if not name or not assignments:
        raise argparse.ArgumentTypeError(f"--try wants NAME:stage.field=value[,...], not {item!r}")
    changes: dict = {}
    for assignment in assignments.split(","):
        key, _, text = assignment.partition("=")
        *stages, field = key.split(".")
        level = changes
        for stage in stages:  # walls.outline.closing: a stage's own stage
            level = level.setdefault(stage, {})
        level[field] = ast.literal_eval(text)
    return name, changes


def _run(rules: list, all_cases: list, workers: int) -> list:
    """Every case under the defaults, ``complete=True`` where a rule is measured against it, and
    each of ``rules`` switched off: a row each (`run_case`)."""
    references = [None] + ([ALWAYS] if any(reference(rule) == ALWAYS for rule in rules) else [])
    jobs = [(*case, rule) for rule in [*references, *rules] for case in all_cases]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(run_case, jobs, chunksize=4))


#: The columns of a case's row in ``rules.csv`` and ``rules_tried.csv``.
KEYS = ["set", "half", "case", "rule", "usable", "faces", "volume", "volume_error", "rms", "flags", "error"]


def _tried(args, all_cases, start: float) -> None:
    """The ``--try`` rows: measured like the rules', written to ``rules_tried.md`` alone, and case
    by case (the defaults' rows too) to ``rules_tried.csv``, so that the cases a config moved
    can be named."""
    tried = dict(args.tried)
    for name, changes in tried.items():
        RULES[name] = ("ad hoc: " + ", ".join(f"{k}={v}" for k, v in changes.items()), changes)
    rows = _run(list(tried), all_cases, args.workers)
    argv = " ".join(args.raw_tried)
    lines = [f"# Guards tried off (benchmarks/rules.py --try, {time.strftime('%Y-%m-%d')}, {tables.commit()})", "",
             f"`python benchmarks/rules.py --try {argv}`: {len(all_cases)} cases, {time.perf_counter() - start:.0f} s. "
             "Each row: the config so switched against the defaults (against `complete=True` where it sets that), "
             "case by case (the module docstring says what moved, better and worse mean).", "",
             *rule_table(rows, list(tried)), "", *tried_flags(rows, list(tried))]
    RESULTS.mkdir(parents=True, exist_ok=True)
    tables.write_csv(RESULTS / "rules_tried.csv", rows, KEYS)
    (RESULTS / "rules_tried.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rules", nargs="+", choices=sorted(RULES), default=list(RULES))
    parser.add_argument("--try", dest="raw_tried", nargs="+", default=[], metavar="NAME:ASSIGNMENTS",
                        help="measure ad-hoc config switches instead of the ledger's rules (rules_tried.md)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--append", action="store_true",
                        help="keep the other rules' rows of an existing rules.csv and rewrite the tables with all of them")
    args = parser.parse_args(argv)
    args.tried = [parse_try(item) for item in args.raw_tried]
    start = time.perf_counter()
    all_cases = cases()
    if args.tried:
        return _tried(args, all_cases, start)
    rows = _run(args.rules, all_cases, args.workers)
    ran = {row["rule"] for row in rows}
    if args.append and (RESULTS / "rules.csv").exists():
        rows = [_typed(r) for r in csv.DictReader(open(RESULTS / "rules.csv")) if r["rule"] not in ran] + rows
    every = [rule for rule in RULES if any(r["rule"] == rule for r in rows)]
    RESULTS.mkdir(parents=True, exist_ok=True)
    tables.write_csv(RESULTS / "rules.csv", rows, KEYS)
    commit = tables.commit()
    lines = [f"# Rules switched off (benchmarks/rules.py, {time.strftime('%Y-%m-%d')}, {commit})", "",
             f"`python benchmarks/rules.py{' --rules ' + ' '.join(args.rules) if args.rules != list(RULES) else ''}"
             f"{' --append' if args.append else ''}`: {len(all_cases)} cases, {time.perf_counter() - start:.0f} s"
             + ("; the other rules' rows were run earlier (`git log` on rules.csv says when)" if args.append else "")
             + ". Each row: the rule switched off against the defaults (the door's rules against `complete=True`), "
             "case by case (the module docstring says what moved, better and worse mean).", "",
             *rule_table(rows, every), "",
             "Flags of the default models, where a truth exists: the models a flag marks, how many of them are more "
             "than 5% off in volume, and how many of the unflagged models are.", "", *flag_table(rows), "",
             *flag_summary(rows), "",
             "Each flag over every default model of the five sets: the models it marks, and those it marks alone "
             "(no other flag).", "", *alone_table(rows)]
    (RESULTS / "rules.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
