"""Roof inference for scans that lack it: planes through the walls' top edges, or a flat cap."""

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.reconstruction.planes import Plane
from o3d_building.reconstruction.roof import RoofConfig, _height_tiers, infer_roof, lacks_roof


def _roofless(kind, seed):
    building = synthetic.make_building(kind, seed=seed, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_roof(scan, building)
    return building, kept.points


@pytest.mark.parametrize("kind,seed", [("gable", 3_000_001), ("gable", 3_000_002), ("shed", 3_000_001), ("flat", 3_000_001)])
def test_a_roofless_scan_gets_its_roof_from_the_walls(kind, seed):
    """Gable ends and a shed's sides show the roof's slopes; a flat roof's walls show its height."""
    building, points = _roofless(kind, seed)
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight
    assert result.roof.lacks_roof and result.roof.inferred_planes >= 1
    assert result.roof.from_walls == ("flat" if kind == "flat" else "sloped")
    # A flat cap on level wall tops may be a hip roof's eaves: the model says so.
    assert ("roof_guessed" in result.flags) == (kind == "flat")
    assert abs(result.volume / building.volume - 1) < 0.05
    assert len(result.polygons) == building.n_polygons
    assert "roof not seen" in result.summary()


# Tuning seeds of the incomplete benchmark (its test seeds end in 0-2): a flat main part with a
# low shed wing, a gable main part with a flat wing, and two flat parts.
@pytest.mark.parametrize("kind,seed", [("L", 3_000_552), ("L", 3_000_554), ("T", 3_000_654)])
def test_a_roofless_building_of_parts_at_two_heights_gets_each_parts_roof(kind, seed):
    """The low wing's walls show its own roof: it is not capped at the main part's height, nor
    the main part at the wing's."""
    building, points = _roofless(kind, seed)
    assert len({round(part.eave, 1) for part in building.parts}) == 2
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight and result.roof.lacks_roof and result.roof.inferred_planes >= 2
    assert abs(result.volume / building.volume - 1) < 0.05
    assert len(result.polygons) == building.n_polygons


def test_a_part_whose_walls_show_no_slope_makes_the_roof_a_guess():
    """A hip main part (level tops, capped flat) beside a shed wing (sloped tops): the roof is
    reported ``"flat"``, so ``complete="auto"`` tries a completion for it."""
    building, points = _roofless("T", 3_000_653)
    assert [part.roof for part in building.parts] == ["hip", "shed"]
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight and result.roof.inferred_planes >= 2 and result.roof.from_walls == "flat"
    assert any(abs(p.normal[2]) < 0.999 for p in result.planes if p.kind == "roof")


def test_height_tiers_part_a_step_and_keep_a_gable_whole():
    along = np.arange(0.0, 10.0, 0.5)
    one_wall = np.zeros(len(along), dtype=np.int64)
    # A gable end: its tops rise 0.3 m a bin (31 degrees); one tier.
    gable = np.column_stack([np.zeros_like(along), along, 3.0 + 0.6 * np.minimum(along, 10.0 - along)])
    assert len(np.unique(_height_tiers(gable, one_wall, RoofConfig()))) == 1
    # A wall shared by a main part and a wing, its tops at 8 m and then 3 m, and a wall of each
    # part beside it: two tiers.
    stepped = np.column_stack([along, np.zeros_like(along), np.where(along < 5.0, 8.0, 3.0)])
    main = np.column_stack([np.zeros_like(along), along, np.full(len(along), 8.0)])
    wing = np.column_stack([np.full(len(along), 10.0), along, np.full(len(along), 3.0)])
    tops = np.concatenate([stepped, main, wing])
    owner = np.repeat([0, 1, 2], len(along))
    tiers = _height_tiers(tops, owner, RoofConfig())
    assert len(np.unique(tiers)) == 2
    assert len(np.unique(tiers[tops[:, 2] > 5.0])) == 1 and len(np.unique(tiers[tops[:, 2] < 5.0])) == 1
    # A one-wall run (a gable end whose corners did not join its eaves) is no part of its own.
    lone = np.concatenate([main, gable + [5.0, 0.0, 6.0]])
    assert len(np.unique(_height_tiers(lone, np.repeat([1, 3], len(along)), RoofConfig()))) == 1


def test_a_hip_roof_the_walls_cannot_show_is_capped_flat_and_closed():
    building, points = _roofless("hip", 3_000_001)
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight and result.roof.from_walls == "flat" and "roof_guessed" in result.flags
    with pytest.warns(ob.DoubtfulModelWarning, match="roof_guessed"):
        ob.reconstruct(points, ob.ReconstructionConfig(complete=False))
    # complete="auto" leaves the cap (a network's roof would be as much a guess), flagged; asked
    # to complete it (complete_unseen_roof), the completed roof still carries the flag.
    auto = ob.reconstruct(points, return_result=True)
    assert auto.volume == pytest.approx(result.volume) and "roof_guessed" in auto.flags
    asked = ob.ReconstructionConfig(completion_policy=ob.CompletionPolicy(complete_unseen_roof=True))
    completed = ob.reconstruct(points, asked, return_result=True)
    assert "the roof was not seen" in completed.completion and "roof_guessed" in completed.flags
    # The cap sits at the eaves: the model holds the walls' volume, less than the truth.
    assert result.volume < building.volume


def test_a_part_capped_flat_beside_a_sloped_wing_is_a_guess_too():
    """A hip main part beside a shed wing (a tuning seed of the incomplete benchmark): the
    wing's sloped sides show its roof, the main part's level tops show none, and the two share
    one height tier. The main part's flat cap is as much a guess as a whole building's."""
    building, points = _roofless("multi", 3_000_951)
    assert {part.roof for part in building.parts} == {"hip", "shed"}
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight and result.roof.inferred_planes >= 2
    assert result.roof.from_walls == "flat" and "roof_guessed" in result.flags
    assert result.volume < building.volume


def test_a_scan_with_its_roof_infers_none():
    building = synthetic.make_building("gable", seed=3_000_001)
    scan = synthetic.sample_surface(building, 12000, seed=0, noise=0.02, include_ground=False)
    result = ob.reconstruct(scan.points, return_result=True)
    assert not result.roof.lacks_roof and result.roof.inferred_planes == 0


def test_lacks_roof_needs_walls_and_no_plane_above_their_mid_height():
    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(0, 10, 500), np.zeros(500), rng.uniform(0, 5, 500)])
    roof = np.column_stack([rng.uniform(0, 10, 500), rng.uniform(0, 5, 500), np.full(500, 5.0)])
    points = np.concatenate([wall, roof])
    wall_plane = Plane(np.array([0.0, 1.0, 0.0]), 0.0, np.arange(500))
    roof_plane = Plane(np.array([0.0, 0.0, 1.0]), -5.0, np.arange(500, 1000))
    assert lacks_roof(points, [wall_plane])
    assert not lacks_roof(points, [wall_plane, roof_plane])
    assert not lacks_roof(points, [roof_plane])  # no walls: an airborne scan, for `walls`
    same, planes, report = infer_roof(points, [wall_plane, roof_plane], 0.1)
    assert same is points and not report.lacks_roof
    _, _, off = infer_roof(points, [wall_plane], 0.1, RoofConfig(mode="never"))
    assert not off.lacks_roof


def test_wall_mode_always_on_a_roofless_scan_raises_no_index_error():
    _, points = _roofless("gable", 3_000_001)
    result = ob.reconstruct(points, ob.ReconstructionConfig(walls=ob.WallConfig(mode="always")), return_result=True)
    assert result.watertight


def test_walls_per_column_counts_each_hypothesis_s_distinct_walls():
    from o3d_building.reconstruction.roof import _walls_per_column

    rng = np.random.default_rng(2)
    owner = rng.choice([3, 7, 8, 20], 60)
    near = rng.random((60, 40)) < 0.2
    near[:, 0] = False
    expected = [len(np.unique(owner[near[:, h]])) for h in range(near.shape[1])]
    assert _walls_per_column(owner, near).tolist() == expected
    assert _walls_per_column(np.zeros(0, dtype=int), np.zeros((0, 5), dtype=bool)).tolist() == [0] * 5
