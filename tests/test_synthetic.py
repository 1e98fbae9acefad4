import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.geometry.polygons import manifold_check, planar_regions

SEEDS = range(6)


@pytest.mark.parametrize("kind", synthetic.KINDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_truth_is_closed_with_analytic_volume_and_recipe_face_count(kind, seed):
    building = synthetic.make_building(kind, seed=seed)
    status, volume = manifold_check(building.vertices, building.triangles)
    assert status == "NoError"
    assert volume > 0
    assert abs(volume - building.volume) <= 1e-6 * building.volume
    assert building.n_polygons == building.expected_polygon_count
    labels = [p.label for p in building.polygons]
    assert labels.count("ground") == 1
    assert labels.count("wall") >= 4


def test_polygon_areas_sum_to_surface_area():
    building = synthetic.make_building("L", seed=3)
    v = building.vertices[building.triangles]
    surface = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum()
    assert sum(p.area for p in building.polygons) == pytest.approx(surface, rel=1e-9)


def test_courtyard_has_holes_in_roof_and_ground():
    building = synthetic.make_building("courtyard", seed=1)
    holed = [p.label for p in building.polygons if p.holes]
    assert sorted(holed) == ["ground", "roof"]


def test_multi_part_has_an_inner_step_wall():
    building = synthetic.make_building("multi", seed=0)
    main, wing = building.parts
    assert wing.top < main.eave
    # The step wall: a wall polygon whose lowest point is at the wing's top, above the ground.
    step = [p for p in building.polygons if p.label == "wall" and p.outer[:, 2].min() > 0.5]
    assert len(step) == 1


def test_rotation_and_offset_are_applied_exactly():
    a = synthetic.make_building("gable", seed=4, rotation_deg=0.0)
    b = synthetic.make_building("gable", seed=4, rotation_deg=90.0, offset=(5.3e5, 6.58e6, 10.0))
    assert b.volume == pytest.approx(a.volume)
    size_a = np.ptp(a.vertices, axis=0)
    size_b = np.ptp(b.vertices, axis=0)
    np.testing.assert_allclose(size_a[[1, 0, 2]], size_b, atol=1e-6)
    assert b.vertices[:, 2].min() == pytest.approx(10.0)


def test_sizes_stay_within_6_to_60_metres():
    for kind in synthetic.KINDS:
        for seed in range(5):
            building = synthetic.make_building(kind, seed=seed, rotation_deg=0.0)
            plan = np.ptp(building.vertices[:, :2], axis=0)
            assert 6.0 <= plan.min() and plan.max() <= 60.0 + 1e-9


def test_scans_are_deterministic_per_seed():
    building = synthetic.make_building("hip", seed=2)
    for scan in (synthetic.sample_surface, synthetic.scan_airborne, synthetic.scan_terrestrial):
        first, again, other = scan(building, 3000, seed=1), scan(building, 3000, seed=1), scan(building, 3000, seed=2)
        np.testing.assert_array_equal(first.points, again.points)
        assert not np.array_equal(first.points, other.points)


def test_surface_points_lie_on_their_face():
    building = synthetic.make_building("T", seed=5)
    scan = synthetic.sample_surface(building, 5000, seed=0)
    planes = building.polygons
    normal = np.array([planes[i].normal for i in scan.polygon_ids])
    offset = np.array([planes[i].offset for i in scan.polygon_ids])
    distance = np.abs(np.einsum("ij,ij->i", scan.points, normal) + offset)
    assert distance.max() < 1e-8


def test_airborne_scan_is_mostly_roof_and_has_no_ground():
    building = synthetic.make_building("gable", seed=0)
    scan = synthetic.scan_airborne(building, 6000, seed=0, wall_density=0.02)
    labels = np.array([p.label for p in building.polygons])[scan.polygon_ids]
    assert (labels == "ground").sum() == 0
    assert (labels == "roof").mean() > 0.9


def test_terrestrial_scan_sees_only_some_walls():
    building = synthetic.make_building("flat", seed=0)
    scan = synthetic.scan_terrestrial(building, 6000, seed=0, n_sides=1)
    seen_walls = {int(i) for i in scan.polygon_ids if building.polygons[i].label == "wall"}
    assert 1 <= len(seen_walls) <= 2


def test_noise_and_outliers_are_parameters():
    building = synthetic.make_building("flat", seed=1)
    scan = synthetic.sample_surface(building, 4000, seed=0, noise=0.05, outliers=0.1)
    assert (scan.polygon_ids == -1).sum() == 400
    clean = synthetic.sample_surface(building, 4000, seed=0)
    assert len(clean) == 4000 == len(scan)


@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.5])
def test_viewpoint_crop_removes_the_requested_fraction(fraction):
    scan = synthetic.sample_surface(synthetic.make_building("U", seed=1), 4000, seed=0)
    kept, removed = synthetic.crop_viewpoint(scan, fraction, seed=3)
    assert len(removed) == round(fraction * 4000)
    assert len(kept) + len(removed) == 4000
    # The removed points are the ones nearest a single viewpoint: a compact region.
    assert np.ptp(removed.points, axis=0).max() < np.ptp(scan.points, axis=0).max()


def test_occlusion_crop_removes_one_whole_face():
    building = synthetic.make_building("gable", seed=1)
    scan = synthetic.sample_surface(building, 4000, seed=0)
    kept, removed = synthetic.crop_occlusion(scan, building, "wall", seed=0)
    faces = set(removed.polygon_ids.tolist())
    assert len(faces) == 1
    (face,) = faces
    assert building.polygons[face].label == "wall"
    assert face not in set(kept.polygon_ids.tolist())


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown building kind"):
        synthetic.make_building("castle")


def test_planar_regions_of_a_cube_are_six():
    import manifold3d

    mesh = manifold3d.Manifold.cube([2.0, 3.0, 4.0]).to_mesh64()
    regions = planar_regions(np.asarray(mesh.vert_properties), np.asarray(mesh.tri_verts, dtype=np.int64))
    assert len(set(regions.tolist())) == 6


@pytest.mark.parametrize("pattern", synthetic.PATTERNS)
def test_every_incomplete_pattern_removes_what_it_names(pattern):
    building = synthetic.make_building("gable", seed=5)
    scan = synthetic.sample_surface(building, 4000, seed=5, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, pattern, seed=5, fraction=0.25)
    assert len(kept) + len(removed) <= len(scan) and len(removed) > 0
    labels = np.array([p.label for p in building.polygons])
    removed_labels = set(labels[removed.polygon_ids])
    kept_labels = labels[kept.polygon_ids]
    if pattern == "roof":
        assert removed_labels == {"roof"} and "roof" not in set(kept_labels)
    if pattern in ("wall", "two_walls"):
        assert removed_labels == {"wall"}
        gone = set(removed.polygon_ids.tolist())
        assert len(gone) == (1 if pattern == "wall" else 2) and not gone & set(kept.polygon_ids.tolist())
    if pattern == "airborne_part":
        assert removed_labels == {"roof"}
        # Walls thinned to 2% of their points, as an airborne scan's (a share of a kept cloud
        # that lost a quarter of its roof points).
        assert np.mean(kept_labels == "wall") < 0.1
    if pattern == "band":
        assert 0.01 < len(removed) / len(scan) < 0.3


def test_thin_walls_keeps_every_roof_point_and_a_sample_of_the_walls():
    building = synthetic.make_building("gable", seed=4)
    scan = synthetic.sample_surface(building, 20000, seed=4, include_ground=False)
    labels = synthetic.point_labels(scan, building)
    airborne = synthetic.thin_walls(scan, building, keep=0.02, seed=5)
    kept_labels = synthetic.point_labels(airborne, building)
    assert np.sum(kept_labels == "roof") == np.sum(labels == "roof")
    walls = np.sum(labels == "wall")
    assert 0.01 * walls < np.sum(kept_labels == "wall") < 0.03 * walls
    assert np.array_equal(synthetic.thin_walls(scan, building, seed=5).points, airborne.points)
