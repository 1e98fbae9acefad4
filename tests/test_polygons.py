import numpy as np

from o3d_building.geometry.polygons import _split_slivers


def _signed_areas(uv, triangles):
    a, b, c = uv[triangles[:, 0]], uv[triangles[:, 1]], uv[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _boundary(triangles):
    edges = {(int(t[k]), int(t[(k + 1) % 3])) for t in triangles for k in range(3)}
    return {e for e in edges if (e[1], e[0]) not in edges}


def test_a_sliver_on_a_collinear_ring_vertex_is_split_away():
    # A pentagon whose vertex 0 lies on the straight line from vertex 4 to vertex 1 (where a
    # neighbouring face's edge ends), triangulated as manifold3d did for City3D #92: triangle
    # (0, 1, 4) has no area.
    p4, p1 = np.array([1.3596, -0.8884]), np.array([-0.2392, 1.5996])
    uv = np.array([p4 + 0.536 * (p1 - p4), p1, [-1.6568, 0.6338], [0.0343, -1.7912], p4])
    triangles = np.array([[0, 1, 4], [1, 3, 4], [1, 2, 3]])
    assert abs(_signed_areas(uv, triangles)[0]) < 1e-12
    mended = _split_slivers(uv, triangles)
    areas = _signed_areas(uv, mended)
    assert len(mended) == 3 and areas.min() > 0.1
    assert np.isclose(areas.sum(), _signed_areas(uv, triangles).sum())
    assert _boundary(mended) == _boundary(triangles) == {(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)}


def test_a_triangulation_without_slivers_is_left_as_it_is():
    uv = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    assert np.array_equal(_split_slivers(uv, triangles), triangles)


def test_faces_pointing_down_are_ground_at_the_bottom_and_a_ceiling_above_it():
    """A face pointing down is never roof: the model's underside (``is_bottom``) is ground, a
    face over another part of the model an outer ceiling."""
    from o3d_building.geometry.polygons import label_for_normal

    normals = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 0, -1.0], [0, 0, -1.0], [0.3, 0, -0.954]])
    labels = label_for_normal(normals, np.array([False, False, True, False, False]))
    assert labels.tolist() == ["roof", "wall", "ground", "ceiling", "ceiling"]
    assert label_for_normal(normals).tolist() == ["roof", "wall", "ground", "ground", "ground"]
