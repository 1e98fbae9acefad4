import numpy as np

from o3d_building.reconstruction.mesh import assemble_mesh
from .test_select import _cube_candidates


def test_box_faces_assemble_into_an_outward_closed_mesh():
    candidates = _cube_candidates()
    centres = np.array([candidates.vertices[f.corners].mean(axis=0) for f in candidates.faces])
    selected = np.all((centres >= -1e-9) & (centres <= np.array([4, 3, 2]) + 1e-9), axis=1)
    model = assemble_mesh(candidates, selected)
    assert model.watertight
    assert abs(model.volume - 24.0) < 1e-9
    assert len(model.polygons) == 6
    assert sorted(p.label for p in model.polygons).count("wall") == 4
    # Outward: every polygon normal points away from the box centre.
    for polygon in model.polygons:
        assert polygon.normal @ (polygon.outer.mean(axis=0) - np.array([2, 1.5, 1])) > 0


def test_nothing_selected_is_reported_not_watertight():
    candidates = _cube_candidates()
    model = assemble_mesh(candidates, np.zeros(len(candidates.faces), dtype=bool))
    assert not model.watertight and model.status == "Empty"


def test_real_models_have_no_zero_area_triangles_and_do_not_self_intersect():
    # City3D #92 and Building3D #10062 came out with a zero-area triangle (three collinear
    # ring vertices joined), which Open3D reports as a self-intersection.
    import o3d_building as ob

    from .conftest import shared_folder

    for path in (shared_folder("city3d") / "92.ply", shared_folder("building3d") / "xyz" / "10062.xyz"):
        mesh = ob.reconstruct(ob.read_point_cloud(path))
        v, t = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
        v = v - v.mean(axis=0)
        areas = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
        assert areas.min() > 1e-4, path.name
        assert not mesh.is_self_intersecting(), path.name
        assert np.all(np.isfinite(np.asarray(mesh.triangle_normals)))


def _box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], dtype=float)
    t = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, t


def test_self_intersections_finds_crossing_touching_and_overlapping_triangles_only():
    from o3d_building.reconstruction.mesh import self_intersections

    # A closed box: neighbours share edges or vertices, nothing else meets.
    v, t = _box((0, 0, 0), (4, 3, 2.5))
    assert len(self_intersections(v + [5.4e5, 6.6e6, 0], t)) == 0
    # Two triangles crossing through each other's interior.
    v = np.array([[0, 0, 0], [2, 0, 0], [1, 2, 0], [1, 1, -1], [1, 1, 1], [1, 3, 0.5]], dtype=float)
    assert self_intersections(v, np.array([[0, 1, 2], [3, 4, 5]])).tolist() == [[0, 1]]
    # A corner of one resting on the other's face (no shared vertex): they touch.
    v = np.array([[0, 0, 0], [2, 0, 0], [1, 2, 0], [1, 0.5, 0], [1, 0.5, 1], [2, 1, 1]], dtype=float)
    assert len(self_intersections(v, np.array([[0, 1, 2], [3, 4, 5]]))) == 1
    # Coplanar: overlapping is caught; two sharing a vertex side by side are fine.
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, 0], [3, 0.5, 0], [0.5, 3, 0]], dtype=float)
    assert len(self_intersections(v, np.array([[0, 1, 2], [3, 4, 5]]))) == 1
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [-2, 0, 0], [0, -2, 0]], dtype=float)
    assert len(self_intersections(v, np.array([[0, 1, 2], [0, 3, 4]]))) == 0
    # Sharing a vertex, folded onto each other along a line: caught.
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [2, 2, 1], [1, 1, -1]], dtype=float)
    assert len(self_intersections(v, np.array([[0, 1, 2], [0, 3, 4]]))) == 1


def test_two_interpenetrating_closed_boxes_are_not_watertight():
    # Each box is closed and manifold, so manifold3d accepts the pair; they cross each other.
    from o3d_building.reconstruction.mesh import ModelMesh, self_intersections
    from o3d_building.geometry.polygons import manifold_check

    va, ta = _box((0, 0, 0), (4, 4, 3))
    vb, tb = _box((2, 2, 1), (6, 6, 4))
    v, t = np.concatenate([va, vb]), np.concatenate([ta, tb + 8])
    status, volume = manifold_check(v, t)
    assert status == "NoError" and volume > 0
    crossings = self_intersections(v, t)
    assert len(crossings) > 0 and np.all(crossings[:, 0] < 12) and np.all(crossings[:, 1] >= 12)
    model = ModelMesh(v, t, [], np.zeros(len(t), dtype=np.int64), status, volume, len(crossings))
    assert not model.watertight


def test_the_underside_is_what_no_part_of_the_model_stands_under():
    """`mesh._over_nothing` on a C-shaped section (two arms joined at one end, each triangle its
    own face): the lower arm's bottom is underside, the upper arm's bottom (over the lower arm)
    is not, nor is any face pointing up or sideways; a wedge's tilted bottom is underside."""
    import manifold3d

    from o3d_building.reconstruction.mesh import _over_nothing

    c_shape = (manifold3d.Manifold.cube([10, 4, 2]) + manifold3d.Manifold.cube([2, 4, 6])
               + manifold3d.Manifold.cube([10, 4, 2]).translate([0, 0, 4]))
    mesh = c_shape.to_mesh()
    v, t = np.asarray(mesh.vert_properties)[:, :3].astype(float), np.asarray(mesh.tri_verts).astype(np.int64)
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    under = _over_nothing(v, t, np.arange(len(t)), n)
    z = v[t].mean(axis=1)[:, 2]
    down = n[:, 2] < -0.5
    assert under[down & (z < 1e-9)].all() and len(under[down & (z < 1e-9)]) >= 2
    assert not under[down & (np.abs(z - 4) < 1e-9)].any() and (down & (np.abs(z - 4) < 1e-9)).any()
    assert not under[~down].any()
    # A wedge: a flat top at 3 m over a bottom rising from 0 to 2 m.
    v = np.array([[0, 0, 0], [4, 0, 2], [4, 4, 2], [0, 4, 0], [0, 0, 3], [4, 0, 3], [4, 4, 3], [0, 4, 3]], float)
    t = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                  [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    assert n[0, 2] < 0 and n[2, 2] > 0
    assert _over_nothing(v, t, np.arange(len(t)), n).tolist() == [True, True] + [False] * 10
