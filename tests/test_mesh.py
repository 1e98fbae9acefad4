import numpy as np

from o3d_building.mesh import assemble_mesh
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
