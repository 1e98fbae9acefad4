import numpy as np
import pytest

from o3d_building.errors import EmptyInputError, NonFiniteInputError
from o3d_building.frame import Recentred, as_points


def test_recentring_round_trips_projected_coordinates_exactly():
    rng = np.random.default_rng(1)
    world = np.array([538000.0, 6584000.0, 30.0]) + rng.uniform(-60, 60, size=(1000, 3))
    frame = Recentred.around(world)
    local = frame.to_local(world)
    assert np.abs(local).max() < 61
    assert np.abs(frame.to_world(local) - world).max() <= 1e-9


def test_as_points_accepts_open3d_legacy_and_tensor_clouds():
    import open3d as o3d

    points = np.arange(12, dtype=float).reshape(4, 3)
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    tensor = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    np.testing.assert_array_equal(as_points(legacy), points)
    np.testing.assert_array_equal(as_points(tensor), points)


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.zeros((5, 2)), "text", [[1, 2]]])
def test_as_points_refuses_bad_shapes(bad):
    with pytest.raises(EmptyInputError):
        as_points(bad)


def test_as_points_refuses_nan():
    with pytest.raises(NonFiniteInputError, match="1 point"):
        as_points(np.array([[0, 0, 0], [np.nan, 0, 0.0]]))
