"""complete="auto": complete only when the scan's own model shows a hole; the fit measure."""

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.completion.network import default_model_path
from o3d_building.completion.policy import CompletionPolicy
from o3d_building.reconstruction.quality import FitReport
from o3d_building.reconstruction.roof import RoofReport
from o3d_building.reconstruction.walls import WallReport

OFFSET = (5e5, 6.5e6, 30.0)


class _Result:
    def __init__(self, watertight=True, hole_edges=0, lacks_roof=False, from_walls="", within=1.0, volume=100.0,
                 unobserved=0.0):
        self.watertight = watertight
        self.unobserved = unobserved
        self.volume = volume
        self.flags = []
        self.walls = WallReport(hole_edges=hole_edges)
        self.roof = RoofReport(lacks_roof=lacks_roof, from_walls=from_walls)
        self.fit = FitReport(0.02, within, 0.4)


def test_policy_reasons_and_choice():
    policy = CompletionPolicy()
    assert policy.reason(_Result()) is None
    assert policy.reason(None) == "no closed model"
    assert policy.reason(_Result(watertight=False)) == "no closed model"
    assert "hole" in policy.reason(_Result(hole_edges=2))
    # Level tops show no roof: a flat cap and a network's roof are both guesses, so the roof
    # alone sends no scan to completion unless asked to (complete_unseen_roof).
    assert policy.reason(_Result(lacks_roof=True, from_walls="flat")) is None
    assert CompletionPolicy(complete_unseen_roof=True).reason(_Result(lacks_roof=True, from_walls="flat")) == "the roof was not seen"
    assert "misses 20%" in policy.reason(_Result(lacks_roof=True, from_walls="flat", within=0.8))
    # The walls showed it, unless the scan was cut off from above: only the completion can tell.
    assert "sloped tops" in policy.reason(_Result(lacks_roof=True, from_walls="sloped"))
    assert "misses 20%" in policy.reason(_Result(within=0.8))
    # With a footprint, a model that misses points shows a hole only where its plan has one.
    assert policy.reason(_Result(within=0.8, unobserved=0.02), max_unobserved=0.08) is None
    assert "misses 20%" in policy.reason(_Result(within=0.8, unobserved=0.2), max_unobserved=0.08)
    plain, completed = _Result(within=0.95, hole_edges=2), _Result(within=0.94)
    assert policy.choose(plain, completed) is completed  # the first model misses points at the hole
    assert policy.choose(plain, _Result(within=0.9)) is plain  # completed explains the scan worse
    assert policy.choose(plain, _Result(watertight=False)) is plain
    assert policy.choose(None, completed) is completed
    # A completion that shrinks the model: kept within max_shrink, but never with a footprint
    # (which shows the plan: the completion may add roof, not take it away).
    smaller = _Result(within=0.94, volume=98.0)
    assert policy.choose(plain, smaller) is smaller
    assert policy.choose(plain, smaller, footprint_given=True) is plain
    assert policy.choose(plain, _Result(within=0.94, volume=103.0), footprint_given=True).volume == 103.0
    assert CompletionPolicy(max_shrink=None).choose(plain, smaller, footprint_given=True) is smaller
    # A first model that explains its points is closed where the building is: it stays.
    explaining = _Result(within=0.995, hole_edges=2)
    assert policy.choose(explaining, _Result(within=1.0)) is explaining
    # Where the roof was not seen, explaining the walls' points says nothing about the roof.
    unseen = _Result(within=1.0, lacks_roof=True, from_walls="flat")
    roofed = _Result(within=0.99)
    assert policy.choose(unseen, roofed) is roofed
    assert policy.choose(unseen, _Result(within=0.97)) is unseen  # within 0.98 of the first's 1.0: worse
    # Where the walls' sloped tops gave the roof, it stays unless the completion found a cut.
    shown = _Result(within=1.0, lacks_roof=True, from_walls="sloped")
    assert policy.choose(shown, _Result(within=1.0)) is shown
    cut = _Result(within=1.0)
    cut.roof.cut_top = True
    assert policy.choose(shown, cut) is cut


def test_a_completed_model_that_replaced_a_guessed_cap_keeps_the_flag():
    policy = CompletionPolicy()
    plain, completed = _Result(lacks_roof=True, from_walls="flat"), _Result()
    plain.flags, completed.flags = ["roof_guessed"], []
    assert policy.carried_flags(plain, completed) == ["roof_guessed"]
    assert policy.carried_flags(plain, plain) == []
    assert policy.carried_flags(plain, _Result(watertight=False)) == []
    plain.flags = ["misses_points"]  # only the roof guess passes on: the completed model was measured itself
    assert policy.carried_flags(plain, completed) == []


def test_a_completion_that_changed_the_shape_is_flagged():
    policy = CompletionPolicy()
    plain = _Result(volume=100.0)
    assert policy.carried_flags(plain, _Result(volume=104.0)) == []  # the scan's own shape, nearly
    assert policy.carried_flags(plain, _Result(volume=130.0)) == ["shape_from_completion"]
    assert policy.carried_flags(plain, _Result(volume=80.0)) == ["shape_from_completion"]
    # The only closed model is the completion's: all of its shape is in question.
    assert policy.carried_flags(None, _Result()) == ["shape_from_completion"]
    assert policy.carried_flags(_Result(watertight=False), _Result()) == ["shape_from_completion"]


def test_auto_leaves_a_complete_scan_alone_and_completes_a_cropped_one():
    if not default_model_path().exists():
        pytest.skip("no bundled completion model")
    config = ob.ReconstructionConfig(complete="auto")
    building = synthetic.make_building("multi", seed=3_000_900, offset=OFFSET)
    scan = synthetic.sample_surface(building, 15000, seed=3_000_900, noise=0.02, include_ground=False)
    whole = ob.reconstruct(scan.points, config, return_result=True)
    assert whole.completion == "" and whole.n_predicted == 0
    assert whole.fit.within > 0.95
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=3_000_900)
    cropped = ob.reconstruct(kept.points, config, return_result=True)
    assert cropped.completion  # it says why it completed (and whether the completion was kept)
    assert cropped.watertight
    with pytest.raises(ValueError, match="complete must be"):
        ob.ReconstructionConfig(complete="yes")


@pytest.mark.parametrize("kind,seed", [("shed", 3_000_151), ("pyramid", 3_000_452)])
def test_auto_completes_a_scan_cut_off_from_above_whose_walls_fake_a_roof(kind, seed):
    """Tuning scans of the incomplete benchmark, 40% cropped from above: the cut wall tops give
    sloped planes, so the walls seem to show the roof and the scan's own model is 30% short,
    with nothing flagged. The bundled network's points lie metres above those tops: the
    completed model is kept, and says its shape came from the completion."""
    if not default_model_path().exists():
        pytest.skip("no bundled completion model")
    building = synthetic.make_building(kind, seed=seed, offset=OFFSET)
    scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_pattern(scan, building, "viewpoint", seed=seed, fraction=0.4)
    plain = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert plain.roof.from_walls == "sloped" and plain.volume / building.volume - 1 < -0.25
    result = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete="auto"), return_result=True)
    assert result.roof.cut_top and "sloped tops" in result.completion
    assert result.watertight and abs(result.volume / building.volume - 1) < 0.05
    assert "shape_from_completion" in result.flags


@pytest.mark.parametrize("complete", [False, "auto"])
def test_a_doubtful_mesh_asked_for_alone_warns_at_the_caller(complete):
    building = synthetic.make_building("gable", seed=3)
    points = synthetic.sample_surface(building, 3000, seed=0).points
    # A dense cluster 30 m above the house: a closed house model leaves it far away.
    cloud = np.concatenate([points, points[:200] + [0, 0, 30.0]])
    with pytest.warns(ob.DoubtfulModelWarning, match="doubtful") as record:
        ob.reconstruct(cloud, ob.ReconstructionConfig(complete=complete))
    assert record[0].filename == __file__


def test_an_airborne_roof_with_a_part_cropped_is_flagged_by_its_oblique_outline():
    """Building3D 100 (the tuning half), 25% of its points removed from a viewpoint: the model
    explains what is left as a smaller building (22% under the whole scan's volume), and only
    the crop's edge, across the outline at odd angles, says so. The whole scan's outline is
    rectilinear and unflagged; a caller's footprint is not the scan's evidence, and is not
    measured."""
    from .conftest import shared_folder

    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "100.xyz").points)
    config = ob.ReconstructionConfig(complete=False)
    whole = ob.reconstruct(points, config, return_result=True)
    assert whole.watertight and "outline_oblique" not in whole.flags
    scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=0, viewpoints=np.array([[1.0, 0.0, 1.0]]))
    cropped = ob.reconstruct(kept.points, config, return_result=True)
    assert cropped.watertight and cropped.volume < 0.85 * whole.volume
    assert "outline_oblique" in cropped.flags
    # Where the flag looks: the oblique footprint edges, in the input's projected frame, run
    # inside the scan's plan extent (grown by the walls' margin) and not one of the whole
    # model's is oblique.
    edges = cropped.oblique_edges.reshape(-1, 2)
    assert len(edges) >= 2 and len(whole.oblique_edges) == 0
    assert np.all(edges >= points[:, :2].min(axis=0) - 1.0) and np.all(edges <= points[:, :2].max(axis=0) + 1.0)
    footprint = np.array([p.outer[:, :2] for p in cropped.polygons if p.label == "ground"][0])
    given = ob.reconstruct(kept.points, config, return_result=True, footprint=footprint)
    assert "outline_oblique" not in given.flags


def test_a_roof_cropped_from_the_top_is_flagged_where_its_model_leaves_the_outline_unfilled():
    """Building3D 10007 (the tuning half) without the 25% of its points nearest a viewpoint above
    it: the model comes back 40% small, its outline straight, but its footprint covers under
    90% of the outline its points gave; the whole scan's model fills its outline."""
    from .conftest import shared_folder

    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "10007.xyz").points)
    config = ob.ReconstructionConfig(complete=False)
    whole = ob.reconstruct(points, config, return_result=True)
    assert whole.watertight and "outline_unfilled" not in whole.flags
    scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, viewpoints=np.array([[0.0, 0.0, 1.0]]))
    cropped = ob.reconstruct(kept.points, config, return_result=True)
    assert cropped.watertight and cropped.volume < 0.7 * whole.volume
    assert "outline_unfilled" in cropped.flags and "outline_oblique" not in cropped.flags
    ground = sum(p.area for p in cropped.polygons if p.label == "ground")
    assert ground < 0.9 * cropped.walls.outline_area
    assert cropped.outline_fill == pytest.approx(ground / cropped.walls.outline_area, rel=0.02)
    assert whole.outline_fill >= 0.9


def test_an_airborne_roof_whose_outline_looks_cut_is_completed_by_the_airborne_model():
    """Building3D 100 (the tuning half) without the 25% of its points nearest PF-Net's first
    viewpoint: the scan's own model is 22% small and flagged ``outline_oblique``; ``"auto"``
    completes it with the network trained on real roofs and comes back within 5%, flagged as a
    shape from the completion. Without the rule, the first model stands (flagged
    ``completion_extends``: the network sees the part cut off)."""
    from o3d_building.completion.network import AIRBORNE_MODEL

    from .conftest import shared_folder

    if not default_model_path(AIRBORNE_MODEL).exists():
        pytest.skip("no bundled airborne model")
    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "100.xyz").points)
    whole = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, viewpoints=synthetic.PFNET_VIEWPOINTS[:1])
    plain = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert plain.volume < 0.85 * whole.volume and "outline_oblique" in plain.flags and plain.walls.lacks_walls
    auto = ob.reconstruct(kept.points, return_result=True)
    assert "outline looks cut" in auto.completion and auto.predictions_kept > 0
    assert abs(auto.volume / whole.volume - 1) < 0.05
    assert "shape_from_completion" in auto.flags
    off = ob.reconstruct(kept.points, ob.ReconstructionConfig(completion_policy=CompletionPolicy(complete_cut_outlines=False)),
                         return_result=True)
    assert off.volume == pytest.approx(plain.volume) and off.completion.endswith("not completed")
    assert "completion_extends" in off.flags  # the network still sees the cut-off part


def test_the_airborne_model_completes_an_airborne_scan_whose_outline_looks_cut_unless_the_caller_names_one():
    from o3d_building.completion.network import AIRBORNE_MODEL

    policy = CompletionPolicy()

    def result(lacks_walls=True, lacks_roof=False, flags=("outline_oblique",)):
        return ob.ReconstructionResult(None, [], [], 0, {}, None, True, 1.0, None, walls=WallReport(lacks_walls=lacks_walls),
                                       roof=RoofReport(lacks_roof=lacks_roof), flags=list(flags))

    cut = result()
    assert policy.outline_cut(cut) == ["outline_oblique"] and policy.reason(cut).startswith("an airborne scan")
    if default_model_path(AIRBORNE_MODEL).exists():
        assert policy.model_for(cut) == str(default_model_path(AIRBORNE_MODEL))
        assert policy.model_for(result(flags=("outline_unfilled",))) == str(default_model_path(AIRBORNE_MODEL))
    assert policy.model_for(cut, "mine.onnx") == "mine.onnx"
    for other in (result(lacks_walls=False), result(lacks_roof=True), result(flags=("misses_points",)), None):
        assert policy.model_for(other) == str(default_model_path())
    assert CompletionPolicy(airborne_model="").model_for(cut) == str(default_model_path())
    assert CompletionPolicy(complete_cut_outlines=False).outline_cut(cut) == []


def test_a_model_whose_bottom_is_not_labelled_ground_still_has_its_outline_checked():
    """Building3D 10011 (the tuning half), whole, walls at odd angles: flagged
    ``outline_oblique``. ``"auto"`` completes it (its outline looks cut), and the completed
    model reaches below its ground face, which is then labelled roof; its downward faces give
    the footprint instead, so the flag and the outline fill are still measured (they were
    not: NaN fill, no flag)."""
    from .conftest import shared_folder

    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "10011.xyz").points)
    result = ob.reconstruct(points, return_result=True)
    assert result.watertight and np.isfinite(result.outline_fill)
    assert "outline_oblique" in result.flags and len(result.oblique_edges) > 0


def test_an_airborne_model_its_completion_network_sees_more_of_is_flagged_and_left_as_it_is():
    """Building3D 10023 (the tuning half) without the 25% of its points nearest a viewpoint above
    it: the model keeps the outline but leaves a courtyard where the roof's middle was cut out,
    35% small, and no check flagged it; the airborne network puts most of its points over that
    courtyard: ``completion_extends``, the same model. The whole scan is not flagged. With
    ``complete_extending`` the crop is completed with those points and comes back within 10%
    of the whole scan's volume (measured: 95%), flagged ``shape_from_completion``, and
    ``plan_unobserved``: the roof over the courtyard stands on predictions alone."""
    from o3d_building.completion.network import AIRBORNE_MODEL

    from .conftest import shared_folder

    if not default_model_path(AIRBORNE_MODEL).exists():
        pytest.skip("no bundled airborne model")
    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "10023.xyz").points)
    whole = ob.reconstruct(points, return_result=True)
    assert whole.watertight and whole.flags == [] and whole.completion == ""
    scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, viewpoints=np.array([[0.0, 0.0, 1.0]]))
    unchecked = ob.reconstruct(kept.points, ob.ReconstructionConfig(completion_policy=CompletionPolicy(check_extent=False)),
                               return_result=True)
    assert unchecked.watertight and unchecked.flags == [] and unchecked.volume < 0.75 * whole.volume
    checked = ob.reconstruct(kept.points, return_result=True)
    assert checked.flags == ["completion_extends"] and "beyond the model's footprint" in checked.completion
    assert checked.volume == pytest.approx(unchecked.volume) and len(checked.polygons) == len(unchecked.polygons)
    assert checked.completion_outside > 0.5 and whole.completion_outside < 0.05 and np.isnan(unchecked.completion_outside)
    with pytest.warns(ob.DoubtfulModelWarning, match="completion_extends"):
        ob.reconstruct(kept.points)
    completed = ob.reconstruct(kept.points, ob.ReconstructionConfig(completion_policy=CompletionPolicy(complete_extending=True)),
                               return_result=True)
    assert completed.watertight and completed.flags == ["shape_from_completion", "plan_unobserved"]
    assert completed.predictions_kept > 0 and completed.unobserved > 0.08 > unchecked.unobserved
    assert completed.volume == pytest.approx(whole.volume, rel=0.1)
    assert completed.completion_outside == pytest.approx(checked.completion_outside)


def test_predictions_outside_counts_those_off_the_scan_beyond_the_footprint_or_over_a_courtyard():
    from o3d_building.reconstruction.quality import plan_footprint
    from o3d_building.completion.policy import predictions_outside

    ring = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    courtyard = np.array([[3.0, 3.0], [3.0, 7.0], [7.0, 7.0], [7.0, 3.0]])
    filled, open_ = plan_footprint([ring]), plan_footprint([ring], [[courtyard]])
    assert filled.area == pytest.approx(100.0) and open_.area == pytest.approx(84.0)
    observed = np.array([[x, y, 3.0] for x in np.arange(0.0, 10.5, 0.5) for y in np.arange(0.0, 10.5, 0.5)
                         if not (3.1 < x < 6.9 and 3.1 < y < 6.9)])
    predicted = np.array([[5.0, 5.0, 3.0],    # over the courtyard, 2 m from its edge and the points
                          [13.0, 5.0, 3.0],   # beyond the footprint grown by 1 m
                          [10.5, 5.0, 3.0],   # within the margin, 0.5 m from the nearest point
                          [2.0, 2.0, 3.0]])   # on the scanned roof
    assert predictions_outside(predicted, observed, filled, keep_out=0.6, margin=1.0) == pytest.approx(0.25)
    assert predictions_outside(predicted, observed, open_, keep_out=0.6, margin=1.0) == pytest.approx(0.5)
    assert predictions_outside(predicted, observed, open_, keep_out=0.6, margin=0.0) == pytest.approx(0.75)
    # A prediction near a scanned point lies on the scanned surface, wherever the model ends.
    assert predictions_outside(predicted, np.vstack([observed, [[13.0, 5.2, 3.0]]]), filled, 0.6, 1.0) == 0.0
    assert predictions_outside(np.zeros((0, 3)), observed, filled, 0.6, 1.0) == 0.0


def test_complete_true_takes_the_airborne_model_for_a_scan_whose_planes_hold_hardly_any_wall():
    from o3d_building.completion.network import AIRBORNE_MODEL
    from o3d_building.reconstruction.planes import Plane

    policy = CompletionPolicy()
    roof = Plane(np.array([0.0, 0.6, 0.8]), -3.0, np.arange(900))
    wall = Plane(np.array([1.0, 0.0, 0.0]), 0.0, np.arange(900, 1000))  # 10% of 1000 points
    sloped = Plane(np.array([0.0, 0.98, 0.2]), 0.0, np.arange(900, 1000))  # 78 degrees: not a wall
    assert policy.model_for_planes([roof, wall], 1000, "mine.onnx") == "mine.onnx"
    assert policy.model_for_planes([roof, wall], 1000) is None
    assert CompletionPolicy(airborne_model="").model_for_planes([roof], 1000) is None
    if not default_model_path(AIRBORNE_MODEL).exists():
        pytest.skip("no bundled airborne model")
    airborne = str(default_model_path(AIRBORNE_MODEL))
    assert policy.model_for_planes([roof, wall], 1001) == airborne
    assert policy.model_for_planes([roof, sloped], 1000) == airborne
    # Through reconstruct: an airborne crop (Building3D 100, the tuning half) completed with it,
    # a walled synthetic crop with the default.
    from .conftest import shared_folder

    points = np.asarray(ob.read_point_cloud(shared_folder("building3d") / "xyz" / "100.xyz").points)
    scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, viewpoints=synthetic.PFNET_VIEWPOINTS[:1])
    chosen = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=True), return_result=True)
    named = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=True, completion_model=airborne), return_result=True)
    assert len(chosen.predictions) > 0
    np.testing.assert_allclose(chosen.predictions, named.predictions)
    building = synthetic.make_building("gable", seed=3, offset=OFFSET)
    walled, _ = synthetic.crop_pattern(synthetic.sample_surface(building, 8000, seed=3, noise=0.02, include_ground=False),
                                       building, "viewpoint", seed=3, fraction=0.25)
    chosen = ob.reconstruct(walled.points, ob.ReconstructionConfig(complete=True), return_result=True)
    default = ob.reconstruct(walled.points, ob.ReconstructionConfig(complete=True, completion_model=str(default_model_path())),
                             return_result=True)
    np.testing.assert_allclose(chosen.predictions, default.predictions)


def test_a_completion_may_add_to_the_model_but_not_shrink_it():
    """With a footprint or without: a scan with a part missing lacks points."""
    plain = _Result(within=0.8, volume=100.0)  # misses points: a completion is wanted
    smaller, larger = _Result(within=0.95, volume=80.0), _Result(within=0.95, volume=130.0)
    assert CompletionPolicy().choose(plain, smaller) is plain
    assert CompletionPolicy().choose(plain, larger) is larger
    assert CompletionPolicy().choose(plain, _Result(within=0.95, volume=97.0)).volume == 97.0
    assert CompletionPolicy(max_shrink=None).choose(plain, smaller) is smaller


def test_a_shrinking_completion_is_kept_where_it_explains_the_points_the_first_model_missed():
    """A first model flagged misses_points (scanned points it does not explain: a roof-gone
    courtyard filled) gives way to a smaller completed model that passes that check; not with
    a footprint given, nor to one that fails it too."""
    plain, smaller = _Result(within=0.7, volume=100.0), _Result(within=1.0, volume=70.0)
    plain.flags = ["misses_points"]
    assert CompletionPolicy().choose(plain, smaller) is smaller
    assert CompletionPolicy().choose(plain, smaller, footprint_given=True) is plain
    still_missing = _Result(within=0.75, volume=70.0)
    still_missing.flags = ["misses_points"]
    assert CompletionPolicy().choose(plain, still_missing) is plain
    plain.flags = []
    assert CompletionPolicy().choose(plain, smaller) is plain


def test_holes_completes_a_roof_cropped_from_the_top_but_not_a_part_beyond_it():
    # complete_extending="holes": the network's points over a hole in the model's plan (a roof
    # cropped from the top leaves one) send it to completion; points beyond the plan (an L's
    # notch, a part cut off) only flag it, as with the default.
    from o3d_building.completion.policy import hole_share, outside_mask, predictions_outside
    from o3d_building.reconstruction.quality import open_plan

    scan = synthetic.scan_airborne(synthetic.make_building("flat", seed=0), 8000, seed=0, noise=0.01, wall_density=0.0)
    centre = scan.points[:, :2].mean(axis=0)
    kept = scan.points[np.linalg.norm(scan.points[:, :2] - centre, axis=1) > 4.0]
    config = ob.ReconstructionConfig(complete=False)
    result = ob.reconstruct(kept, config, return_result=True)
    grid = np.stack(np.meshgrid(np.linspace(-2, 2, 9), np.linspace(-2, 2, 9)), axis=-1).reshape(-1, 2) + centre
    over_hole = np.c_[grid, np.full(len(grid), scan.points[:, 2].max())]
    beyond = over_hole + np.array([60.0, 0.0, 0.0])
    plan = open_plan(result.polygons)
    margin = config.completion_policy.outside_margin
    out_hole, out_beyond = (outside_mask(p, kept, plan, config.predicted.keep_out, margin) for p in (over_hole, beyond))
    assert hole_share(over_hole, out_hole, result.polygons) > 0.9
    assert hole_share(beyond, out_beyond, result.polygons) == 0.0
    assert predictions_outside(beyond, kept, plan, 3.0, 1.0) == 1.0
    assert hole_share(np.zeros((0, 3)), np.zeros(0, dtype=bool), result.polygons) == 0.0
    holes = CompletionPolicy(complete_extending="holes")
    assert holes.completes_extending(over_hole, out_hole, result.polygons)
    assert not holes.completes_extending(beyond, out_beyond, result.polygons)
    assert CompletionPolicy(complete_extending=True).completes_extending(beyond, out_beyond, result.polygons)
    assert not CompletionPolicy().completes_extending(over_hole, out_hole, result.polygons)


def test_complete_extending_takes_only_its_three_values():
    with pytest.raises(ValueError, match="complete_extending"):
        CompletionPolicy(complete_extending="hole")
