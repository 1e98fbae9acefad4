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
