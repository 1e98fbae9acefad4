"""Property tests: contracts that hold for every input."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.geometry.polygons import manifold_check


@settings(max_examples=25, deadline=None)
@given(kind=st.sampled_from(synthetic.KINDS), seed=st.integers(0, 10_000))
def test_every_truth_mesh_is_closed_with_its_recipe_count(kind, seed):
    building = synthetic.make_building(kind, seed=seed)
    status, volume = manifold_check(building.vertices, building.triangles)
    assert status == "NoError"
    assert abs(volume - building.volume) <= 1e-6 * building.volume
    assert building.n_polygons == building.expected_polygon_count


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(0, 400),
    spread=st.sampled_from([0.0, 1e-6, 1.0, 50.0]),
    offset=st.sampled_from([0.0, 5.3e5]),
    seed=st.integers(0, 1000),
)
def test_any_cloud_gives_a_closed_mesh_or_a_typed_error(n, spread, offset, seed):
    points = offset + spread * np.random.default_rng(seed).normal(size=(n, 3))
    try:
        mesh = ob.reconstruct(points, ob.ReconstructionConfig(select=ob.SelectConfig(time_limit=2.0)))
    except ob.BuildingError:
        return
    status, volume = manifold_check(np.asarray(mesh.vertices), np.asarray(mesh.triangles))
    assert status == "NoError" and volume > 0
