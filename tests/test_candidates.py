import numpy as np
import pytest

from .test_select import _cube_candidates, _random_candidates


def test_box_arrangement_shares_vertices_and_every_segment_has_faces():
    candidates = _cube_candidates()
    assert len(candidates.faces) >= 6
    # Adjacent faces meet exactly: each of the box's 8 corners is one welded vertex.
    corners = np.array([[x, y, z] for x in (0, 4) for y in (0, 3) for z in (0, 2)], float)
    for corner in corners:
        assert (np.linalg.norm(candidates.vertices - corner, axis=1) < 1e-12).sum() == 1
    assert all(len(fs) >= 1 for fs in candidates.segment_faces)
    # Faces are convex and counter-clockwise about their plane normal.
    for face in candidates.faces:
        p = candidates.vertices[face.corners]
        n = candidates.normals[face.plane]
        cross = np.cross(np.roll(p, -1, 0) - p, np.roll(p, -2, 0) - np.roll(p, -1, 0)) @ n
        assert np.all(cross > -1e-9)


def test_support_limits_the_cuts():
    from o3d_building.reconstruction.candidates import CandidateConfig, generate_candidates

    # Two walls far apart in x, and a roof over only the first: the roof is not cut by the
    # far wall when its support stops before it.
    normals = np.array([[0, 0, 1.0], [1, 0, 0], [1, 0, 0]])
    offsets = np.array([-5.0, 0.0, -50.0])
    support = [np.array([[0, 0, 5], [10, 10, 5.0]]), np.array([[0, 0, 0], [0, 10, 5.0]]), np.array([[50, 0, 0], [50, 10, 5.0]])]
    box = np.array([[0, 0, 0], [50, 10, 5.0]])
    limited = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=1.0))
    full = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=100.0))
    assert len(limited.faces) < len(full.faces)


def test_planes_that_miss_the_box_give_no_candidates():
    from o3d_building.reconstruction.candidates import generate_candidates

    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    offsets = np.array([-100.0, -200.0, -300.0, 100.0])  # z = 100, x = 200, y = 300, z = -100
    support = [np.zeros((0, 3))] * 4
    result = generate_candidates(normals, offsets, support, np.array([[0.0, 0.0, 0.0], [10.0, 8.0, 6.0]]))
    assert len(result) == 0 and result.segments.shape == (0, 2)


def test_an_arrangement_past_max_faces_is_given_up_typed():
    import pytest

    from o3d_building.reconstruction.candidates import ArrangementTooLarge, CandidateConfig, generate_candidates
    from o3d_building.errors import ReconstructionFailed

    # Twelve planes in general position over a box: all cut by all, far more than 40 faces.
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(12, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.uniform(-1, 1, 12)
    support = [np.zeros((1, 3))] * 12
    box = np.array([[-3.0, -3, -3], [3, 3, 3]])
    full = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=100.0))
    assert len(full.faces) > 40
    with pytest.raises(ArrangementTooLarge, match="more than 40 candidate faces") as caught:
        generate_candidates(normals, offsets, support, box, CandidateConfig(margin=100.0, max_faces=40))
    assert isinstance(caught.value, ReconstructionFailed)
    # Room enough: the same arrangement.
    roomy = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=100.0, max_faces=2 * len(full.faces)))
    assert len(roomy.faces) == len(full.faces)


def test_counts_along_lines_match_a_search_on_each_line():
    """`_count_on_line` counts, for all lines at once, what `np.searchsorted` counts on each
    line's own sorted entries (ties included: side "right" inclusive, "left" not)."""
    from o3d_building.reconstruction.candidates import _count_on_line

    rng = np.random.default_rng(3)
    line = np.sort(rng.integers(0, 6, 200))
    t = np.round(rng.uniform(-5, 5, 200), 1)  # rounded: many ties
    order = np.lexsort((t, line))
    line, t = line[order], t[order]
    query_line = rng.integers(0, 7, 300)  # line 6 has no entries
    query_t = np.concatenate([rng.choice(t, 150), np.round(rng.uniform(-6, 6, 150), 1)])
    for inclusive, side in ((True, "right"), (False, "left")):
        expected = [np.searchsorted(t[line == q], x, side=side) for q, x in zip(query_line, query_t)]
        assert _count_on_line(line, t, query_line, query_t, inclusive).tolist() == expected


def test_a_sliver_closed_by_welding_leaves_no_fold_and_no_third_face_of_a_plane():
    """Welding vertices 2 cm apart can close a sliver cell so that a ring runs along a segment
    and back (a, b, a). Such a fold is no border: every segment has at most two faces of each
    plane (the two sides of a line in it), and no ring folds. Eight random planes in a 6 m box
    weld two such slivers; before, one segment had three faces of one plane, and on a
    roof-gone hip's completed arrangement (incomplete benchmark, hip 3 000 302) no closed model
    could be selected."""
    candidates = _random_candidates()
    plane = np.array([f.plane for f in candidates.faces])
    for faces in candidates.segment_faces:
        assert np.bincount(plane[faces]).max(initial=0) <= 2
    for face in candidates.faces:
        ring = face.ring.tolist()
        assert len(ring) >= 3 and all(ring[k - 1] != ring[(k + 1) % len(ring)] for k in range(len(ring)))


def test_a_closed_selection_carried_onto_a_wider_arrangement_stays_closed_with_the_same_area():
    """The search's warm start: every cell of the wider arrangement lies in one cell of the
    narrower one, so the carried selection keeps every segment at 0 or 2 faces."""
    import o3d_building as ob
    from o3d_building import synthetic
    from o3d_building.reconstruction.candidates import CandidateConfig, generate_candidates, refined_selection
    from o3d_building.reconstruction.mesh import assemble_mesh
    from o3d_building.reconstruction.search import search_arrangements
    from o3d_building.reconstruction.steps import infer_roof_and_walls, join_predictions, prepare

    config = ob.ReconstructionConfig(complete=False)
    points = synthetic.sample_surface(synthetic.make_building("L", seed=0), 20000, seed=0, noise=0.02).points
    prepared = prepare(points, config)
    inferred, _ = infer_roof_and_walls(join_predictions(prepared, np.zeros((0, 3)), config.roof, config), prepared, None,
                                       config.roof, config)
    coarse = search_arrangements(inferred.planes, inferred.points, inferred.n_scanned, prepared.spacing, config.energy,
                                 config, {})
    assert coarse.closed
    planes = inferred.planes
    box = np.stack([inferred.points.min(axis=0), inferred.points.max(axis=0)])
    fine = generate_candidates(np.array([p.normal for p in planes]), np.array([p.offset for p in planes]),
                               [inferred.points[p.inliers] for p in planes], box, CandidateConfig(margin=1e6))
    assert len(fine.faces) > len(coarse.candidates.faces)
    carried = refined_selection(coarse.candidates, coarse.selected, fine)
    per_segment = np.bincount(fine.segment_of_entry[carried[fine.segment_face_ids]], minlength=len(fine.segments))
    assert set(np.unique(per_segment)) <= {0, 2}
    area = lambda c, s: sum(f.area for f, keep in zip(c.faces, s) if keep)  # noqa: E731
    assert area(fine, carried) == pytest.approx(area(coarse.candidates, coarse.selected), rel=1e-9)
    assert assemble_mesh(fine, carried).watertight
    assert not refined_selection(coarse.candidates, np.zeros_like(coarse.selected), fine).any()
