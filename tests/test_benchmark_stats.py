"""The benchmarks' own helpers: the completion benchmark's seed statistics (benchmarks/completion.py:
ratio_interval) and the solver log of benchmarks/solver_limits.py."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "completion.py"
_spec = importlib.util.spec_from_file_location("completion_benchmark", _PATH)
completion = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(completion)


def test_ratio_of_a_row_scaled_by_a_constant_is_that_constant_in_every_draw():
    rng = np.random.default_rng(1)
    other = rng.gamma(2.0, 5.0, size=(1, 200))
    result = completion.ratio_interval(0.7 * other, other, draws=2000)
    assert result["ratio"] == pytest.approx(0.7)
    assert result["low"] == pytest.approx(0.7) and result["high"] == pytest.approx(0.7)
    assert result["share_below_1"] == 1.0


def test_seed_spread_widens_the_interval_and_equal_rows_straddle_one():
    rng = np.random.default_rng(2)
    buildings = rng.gamma(2.0, 5.0, size=200)
    # Same buildings, seeds that shift the whole row by up to +-20%: the ratio's interval must
    # hold 1 and be wider than with seeds that agree.
    spread = buildings * rng.uniform(0.8, 1.2, size=(4, 1))
    agree = np.tile(buildings, (4, 1))
    wide = completion.ratio_interval(spread, spread[::-1], draws=4000)
    narrow = completion.ratio_interval(agree, agree, draws=4000)
    assert wide["low"] < 1 < wide["high"]
    assert 0.2 < wide["share_below_1"] < 0.8
    assert wide["high"] - wide["low"] > 10 * (narrow["high"] - narrow["low"])
    assert wide["seeds"] == [4, 4]


def test_ratio_interval_is_seeded_and_refuses_different_test_sets():
    rng = np.random.default_rng(3)
    a, b = rng.gamma(2.0, 5.0, size=(3, 50)), rng.gamma(2.0, 5.0, size=(2, 50))
    assert completion.ratio_interval(a, b, seed=5) == completion.ratio_interval(a, b, seed=5)
    with pytest.raises(ValueError, match="different test sets"):
        completion.ratio_interval(a, b[:, :40])


def _row(run, seed, cds, source="measured"):
    return {"run": run, "seed": seed, "cd": float(np.mean(cds)), "cd_each": list(map(float, cds)), "source": source}


def _record(rows_by_variant, diagnostic=(), fingerprint=None):
    record = {"seeds": {v: {"seeds": {str(r["seed"]): r for r in rows}} for v, rows in rows_by_variant.items()},
              "diagnostic": list(diagnostic)}
    if fingerprint is not None:
        record["test_fingerprint"] = fingerprint
    return record


def test_record_is_carried_only_where_the_runs_measured_now_reproduce_it():
    rng = np.random.default_rng(4)
    seed0, seed1, diag = (rng.gamma(2.0, 5.0, size=20) for _ in range(3))
    record = _record({"ours": [_row("cpu_ours", 0, seed0), _row("cpu_ours_seed1", 1, seed1)]}, [_row("cpu_diag", 0, diag)])
    carried, reason = completion.carry_record(record, [_row("cpu_ours", 0, seed0 + 1e-8)], "abc", {"cpu_ours"})
    assert set(carried) == {"cpu_ours_seed1", "cpu_diag"}
    assert carried["cpu_ours_seed1"] == ("ours", {**record["seeds"]["ours"]["seeds"]["1"], "source": "record"})
    assert carried["cpu_diag"][0] is None
    assert "1 runs measured now reproduce" in reason
    # A run measured now that no longer gives its recorded CDs (metric, data or training
    # changed): nothing is carried, and the reason names the run.
    changed = seed0.copy()
    changed[3] += 0.01
    carried, reason = completion.carry_record(record, [_row("cpu_ours", 0, changed)], "abc", {"cpu_ours"})
    assert carried == {} and "cpu_ours does not reproduce" in reason
    carried, reason = completion.carry_record(record, [_row("cpu_ours", 0, seed0[:10])], "abc", {"cpu_ours"})
    assert carried == {} and "20 buildings then and 10 now" in reason


def test_record_of_another_test_set_or_with_nothing_to_check_is_not_carried():
    cds = np.arange(1.0, 11.0)
    record = _record({"ours": [_row("cpu_ours", 0, cds), _row("cpu_ours_seed1", 1, cds)]}, fingerprint="abc")
    assert completion.carry_record(record, [_row("cpu_ours", 0, cds)], "xyz", {"cpu_ours"})[0] == {}
    # Same test set by its fingerprint: carried without an overlapping run.
    assert set(completion.carry_record(record, [], "abc", set())[0]) == {"cpu_ours", "cpu_ours_seed1"}
    del record["test_fingerprint"]
    carried, reason = completion.carry_record(record, [], "abc", set())
    assert carried == {} and "names no test set" in reason
    assert completion.carry_record(None, [], "abc", set()) == ({}, "no earlier result")


def test_split_fingerprint_ignores_rounding_noise_but_not_a_changed_point():
    rng = np.random.default_rng(5)
    test = {"high": rng.normal(size=(4, 8, 4)).astype(np.float32), "fine": rng.normal(size=(4, 6, 3)).astype(np.float32)}
    same = {k: v.astype(np.float64) + 1e-9 for k, v in test.items()}
    moved = {k: v.copy() for k, v in test.items()}
    moved["fine"][2, 1, 0] += 1e-3
    assert completion.split_fingerprint(test) == completion.split_fingerprint(same)
    assert completion.split_fingerprint(test) != completion.split_fingerprint(moved)


def test_seed_summary_mixes_measured_and_carried_runs_and_refuses_a_seed_twice():
    rng = np.random.default_rng(6)
    ours = [_row("cpu_ours", 0, rng.gamma(2.0, 5.0, size=30)), _row("cpu_ours_seed1", 1, rng.gamma(2.0, 5.0, size=30), "record")]
    base = [_row("cpu_pfnet_like", 0, rng.gamma(2.0, 6.0, size=30))]
    summary = completion.summarise_seeds({"pfnet_like": base, "ours": ours})
    assert list(summary) == ["ours", "pfnet_like"] and list(summary["ours"]["seeds"]) == ["0", "1"]
    assert summary["ours"]["cd_mean"] == pytest.approx(np.mean([r["cd"] for r in ours]))
    expected = np.mean([r["cd_each"] for r in ours]) / np.mean(base[0]["cd_each"])
    assert summary["pfnet_like"]["ours_ratio"]["ratio"] == pytest.approx(expected)
    with pytest.raises(ValueError, match="two runs of the same seed"):
        completion.summarise_seeds({"ours": ours + [_row("cpu_ours_again", 1, ours[1]["cd_each"])]})


def test_diagnostic_patterns_match_in_order_once_and_fail_on_no_match():
    # cpu_fc_ours twice: its checkpoint is here and it is in the record.
    names = ["cpu_bn_ours", "cpu_fc_ours", "cpu_fc_ours_seed1", "cpu_2res_pfnet_like", "cpu_fc_ours"]
    assert completion._match_runs(["cpu_fc_*", "cpu_fc_ours", "cpu_2res_pfnet_like"], names) == [
        "cpu_fc_ours", "cpu_fc_ours_seed1", "cpu_2res_pfnet_like"]
    with pytest.raises(SystemExit, match="cpu_zz"):
        completion._match_runs(["cpu_zz*"], names)


def test_attention_use_reads_the_gates_and_is_none_without_attention():
    torch = pytest.importorskip("torch")
    from training.config import get_config
    from training.model import Generator

    rng = np.random.default_rng(7)
    config = get_config("tiny")
    samples = {"high": rng.normal(size=(4, config.n_high, 4)).astype(np.float32),
               "low": rng.normal(size=(4, config.n_low, 4)).astype(np.float32)}
    torch.manual_seed(0)
    generator = Generator(config).eval()
    # Gates as initialised (0): the attention changes no feature, whatever its weights.
    use = completion.attention_use(generator, samples)
    assert use["scale_range"] == [1.0, 1.0] and use["gates"] == [0.0] * 8
    low, median, high = use["nw_quantiles"]
    assert low <= median <= high
    with torch.no_grad():
        for encoder in generator.encoders:
            encoder.gates.fill_(0.5)
    use = completion.attention_use(generator, samples)
    assert use["scale_range"] == pytest.approx([1 + 0.5 * (low - 1), 1 + 0.5 * (high - 1)])
    assert -1.0 <= use["corr_curvature"] <= 1.0
    assert completion.attention_use(Generator(get_config("tiny", "no_attention")), samples) is None


def test_solver_log_sees_every_selection_of_a_reconstruction(monkeypatch):
    # benchmarks/solver_limits.py counts the solves that stopped at their limit; a table of no
    # solves would say "none stopped" about solves the wrapping never saw.
    import o3d_building as ob
    from o3d_building import synthetic

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "solver_limits.py"
    monkeypatch.syspath_prepend(str(path.parent))  # it imports reconstruction.py beside it
    spec = importlib.util.spec_from_file_location("solver_limits_benchmark", path)
    limits = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(limits)
    building = synthetic.make_building("gable", seed=3)
    scan = synthetic.sample_surface(building, 6000, seed=3, noise=0.01, include_ground=False)
    with limits.SolveLog() as log:
        result = ob.reconstruct(scan.points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight
    assert len(log.solves) == result.solver.attempts >= 1
    assert all(s["status"] == "optimal" and s["limit"] > 0 and s["variables"] > 0 for s in log.solves)


def _benchmark(name: str):
    """benchmarks/<name>.py, loaded as a module (the benchmarks are scripts, not a package)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tried_flags_counts_off_flagged_silent_and_flagged_whole_models_per_config():
    rules = _benchmark("rules")

    def row(rule, set_, error, flags, usable=True):
        out = {"rule": rule, "set": set_, "usable": usable, "flags": flags}
        return out if error is None else {**out, "volume_error": error}

    rows = [row("default", "real_crops", 0.20, "completion_extends"),   # flagged, off
            row("default", "real_crops", 0.01, "outline_oblique"),      # flagged, right
            row("default", "real_crops", 0.30, ""),                     # silent
            row("default", "real_whole", None, "outline_oblique"),
            row("default", "real_whole", None, ""),
            row("other", "real_crops", 0.20, ""),                       # now silent
            row("other", "synthetic_incomplete", 0.10, ""),             # silent
            row("other", "real_whole", None, "", usable=False)]         # unusable counts as flagged
    lines = rules.tried_flags(rows, ["other"])
    default = next(line for line in lines if line.startswith("| default |"))
    other = next(line for line in lines if line.startswith("| other |"))
    assert default == "| default | 1 of 2 (50%) | 0 | 1 | 1 of 2 |"
    assert other == "| other | 0 of 0 (0%) | 1 | 1 | 1 of 1 |"


def test_a_try_writes_every_case_row_beside_its_table(monkeypatch, tmp_path):
    # The --try table counts the models a config moved; its csv names them, case by case.
    import argparse
    import csv

    rules = _benchmark("rules")
    monkeypatch.setattr(rules, "RESULTS", tmp_path)
    rows = [{"set": "real_whole", "half": "first", "case": "city3d-0", "rule": rule, "usable": True, "faces": faces,
             "volume": 100.0, "rms": 0.1, "flags": ""} for rule, faces in (("default", 6), ("halved", 7))]
    monkeypatch.setattr(rules, "_run", lambda names, cases, workers: rows)
    monkeypatch.setitem(rules.RULES, "halved", ("", {}))
    args = argparse.Namespace(tried=[("halved", {"select": {"mip_gap": 0.5}})], raw_tried=["halved:select.mip_gap=0.5"],
                              workers=1)
    rules._tried(args, [("real_whole", "first", "city3d-0", None, None, None)], 0.0)
    written = list(csv.DictReader(open(tmp_path / "rules_tried.csv")))
    assert [(r["rule"], r["faces"]) for r in written] == [("default", "6"), ("halved", "7")]
    assert (tmp_path / "rules_tried.md").read_text().count("| halved |") >= 1


def test_a_wireframe_plan_fills_its_faces_across_a_drawing_gap(tmp_path):
    # A 10 x 6 m hip-less gable drawn as people draw wireframes: the ridge and one eave end
    # 0.2 m short of where they meet; the plan is still the whole rectangle.
    import shapely

    wireframe = _benchmark("flags_wireframe")
    path = tmp_path / "gable.obj"
    path.write_text("v 0 0 3\nv 10 0 3\nv 10 6 3\nv 0 6 3\nv 0 3 5\nv 9.8 3 5\nv 0.2 0 3\n"
                    "l 7 2\nl 2 3\nl 3 4\nl 4 1\nl 5 6\nl 1 5\nl 4 5\n")
    plan = wireframe.wireframe_plan(path)
    assert plan.area == pytest.approx(60.0, rel=0.01)
    assert wireframe.plan_difference(plan, plan) == pytest.approx(0.0)
    # A model one metre short along x: 6 of 60 m^2 differ.
    short = shapely.box(0, 0, 9, 6)
    assert wireframe.plan_difference(short, shapely.box(0, 0, 10, 6)) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="no edges"):
        (tmp_path / "empty.obj").write_text("v 0 0 0\n")
        wireframe.wireframe_plan(tmp_path / "empty.obj")


def test_off_judges_a_crop_by_its_volume_too_and_skips_open_models():
    wireframe = _benchmark("flags_wireframe")
    assert wireframe.is_off({"closed": True, "plan_difference": 0.05}, 0.12) is False
    assert wireframe.is_off({"closed": True, "plan_difference": 0.2}, 0.12) is True
    assert wireframe.is_off({"closed": True, "plan_difference": 0.05, "volume_error": -0.3}, 0.12) is True
    assert wireframe.is_off({"closed": False}, 0.12) is None


def test_door_points_snap_a_cropped_gables_true_missing_points_onto_its_roof(monkeypatch):
    # generalisation.py's net_door / net_snapped rows: the door's support made of given points.
    # Given the true missing points of a gable cropped from the top, those that snap land on
    # the roof planes the scan still shows, and the door's patches stay near the truth too.
    from o3d_building import synthetic

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # for incomplete.py, houses.py
    generalisation = _benchmark("generalisation")
    building = synthetic.make_building("gable", seed=1)
    scan = synthetic.scan_airborne(building, 8000, seed=1, noise=0.01, wall_density=0.02)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=0)
    truth = removed.points[np.random.default_rng(0).choice(len(removed.points), 256, replace=False)]
    points = generalisation.door_points(kept.points, truth)
    assert set(points) == {"net_door", "net_snapped"}
    assert len(points["net_snapped"]) > 0 and len(points["net_door"]) >= len(points["net_snapped"])
    from scipy.spatial import cKDTree

    surface = cKDTree(removed.points)
    assert np.percentile(surface.query(points["net_snapped"])[0], 90) < 0.3
    assert np.percentile(surface.query(points["net_door"])[0], 50) < 0.5


def test_solver_options_compares_each_variant_with_the_recorded_selections():
    """Every recorded branch-and-bound solve is solved again under each variant; the defaults
    give back the recorded selections, and the table has a row a variant."""
    bench = _benchmark("solver_options")
    root = Path(__file__).resolve().parents[1] / "o3d_building" / "samples"
    solves = bench.record_solves([root / "L.ply", root / "hip.ply", root / "multi.ply"])
    assert solves and all(s[5].x is not None for s in solves)
    rows = bench.compare(solves, reps=1)
    assert [r["variant"] for r in rows] == list(bench.VARIANTS)
    defaults = rows[0]
    assert defaults["solves"] >= 1 and not defaults["other"]
    assert defaults["same"] + len(defaults["limited"]) == defaults["solves"]
    lines = bench.table(rows, solves, 1, 1.0, [])
    assert len([line for line in lines if line.startswith("| ")]) == 1 + len(bench.VARIANTS)


def _prism(ridge_y: float, ridge_z: float, eave_low_y: float, eave_high_y: float, length: float = 10.0,
           width: float = 6.0) -> list:
    """A closed model of a house ``length`` metres along x: a roof from the eave at y=0 (height
    ``eave_low_y``) to a ridge at (``ridge_y``, ``ridge_z``) and down to the eave at y=width
    (``eave_high_y``); a ridge at y=0 or y=width makes a shed. Polygons with outward normals."""
    from o3d_building.geometry.polygons import Polygon

    section = [(0.0, 0.0), (width, 0.0), (width, eave_high_y)]
    section += [(ridge_y, ridge_z)] if 0 < ridge_y < width else []
    section += [(0.0, eave_low_y)]
    rings = [np.array([[x, y, z] for y, z in section]) for x in (0.0, length)]
    k = len(section)
    faces = [rings[0], rings[1][::-1]]
    faces += [np.array([rings[0][i], rings[0][(i + 1) % k], rings[1][(i + 1) % k], rings[1][i]]) for i in range(k)]
    centre = np.concatenate(rings).mean(axis=0)
    out = []
    for ring in faces:
        normal = np.cross(ring[1] - ring[0], ring[2] - ring[0])
        normal /= np.linalg.norm(normal)
        if (ring.mean(axis=0) - centre) @ normal < 0:
            normal = -normal
        out.append(Polygon(ring, normal=normal))
    return out


def test_cut_signals_measure_a_gables_slopes_and_a_sheds_high_side():
    signals = _benchmark("cut_signals")
    gable = _prism(3.0, 6.0, 4.0, 4.0)
    assert signals.asymmetry(gable) == pytest.approx(0.0, abs=1e-9)
    assert signals.high_walls(gable) == 0.0
    # The same slopes with the ridge a metre off the middle: runs of 2 and 4 m, one eave higher.
    lopsided = _prism(2.0, 6.0, 6.0 - 2.0 * 2.0 / 3.0, 6.0 - 4.0 * 2.0 / 3.0)
    assert signals.asymmetry(lopsided) == pytest.approx(0.5)
    # A shed: its one face rises away from the wall at y=0, 2 m above the lowest eave.
    shed = _prism(0.0, 6.0, 6.0, 4.0)
    assert signals.asymmetry(shed) == 0.0
    assert signals.high_walls(shed) == pytest.approx(0.5)
