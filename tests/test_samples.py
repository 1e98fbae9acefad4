import numpy as np

from o3d_building import samples, synthetic


def test_every_sample_loads_small_and_matches_its_recipe():
    assert {"gable", "hip", "L", "airborne_gable"} <= set(samples.names())
    for name in samples.names():
        assert samples.path(name).stat().st_size < 400_000
        cloud = samples.load(name)
        meta = samples.info(name)
        assert len(cloud.points) == meta["n_points"]
        truth = samples.truth(name)
        # The shipped points were drawn from the regenerated truth: same extent within the noise.
        lo, hi = np.asarray(cloud.points).min(axis=0), np.asarray(cloud.points).max(axis=0)
        tlo, thi = truth.vertices.min(axis=0), truth.vertices.max(axis=0)
        assert np.abs(lo - tlo).max() < 0.5 and np.abs(hi - thi).max() < 0.5


def test_sample_is_the_generator_output_at_its_seed():
    meta = samples.info("gable")
    building = synthetic.make_building(meta["kind"], seed=meta["seed"])
    scan = synthetic.sample_surface(building, meta["n_points"], seed=meta["seed"], noise=meta["noise_m"])
    np.testing.assert_array_equal(np.asarray(samples.load("gable").points), scan.points)
