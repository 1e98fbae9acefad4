import json

import numpy as np
import pytest

from o3d_building.completion.network import (
    CompletionModel, complete, curvature, default_model_path, farthest_point_sample, network_inputs, normalise,
)
from o3d_building.errors import ModelFileError


def test_curvature_is_zero_on_a_plane_and_high_at_a_corner():
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(0, 1, 500), rng.uniform(0, 1, 500), np.zeros(500)])
    assert curvature(plane).max() < 1e-10
    corner = np.concatenate([plane, np.column_stack([np.zeros(500), rng.uniform(0, 1, 500), rng.uniform(0, 1, 500)])])
    curv = curvature(corner)
    near_edge = np.abs(corner[:, 0]) < 0.05
    assert curv[near_edge & (corner[:, 2] < 0.05)].mean() > 10 * curv[~near_edge].mean()


def test_farthest_point_sample_spreads_and_pads():
    rng = np.random.default_rng(1)
    cluster = np.concatenate([rng.normal(0, 0.01, (990, 3)), rng.normal(5, 0.01, (10, 3))])
    idx = farthest_point_sample(cluster, 2, seed=0)
    assert np.linalg.norm(cluster[idx[0]] - cluster[idx[1]]) > 4.0
    padded = farthest_point_sample(cluster[:5], 8, seed=0)
    assert len(padded) == 8 and set(range(5)) <= set(padded.tolist())


def test_network_inputs_are_normalised_features():
    rng = np.random.default_rng(2)
    points, centre, scale = normalise(rng.uniform(0, 10, (3000, 3)) + [5e5, 6.5e6, 0])
    assert np.linalg.norm(points, axis=1).max() == pytest.approx(1.0)
    high, low = network_inputs(points, 256, 64)
    assert high.shape == (256, 4) and low.shape == (64, 4) and high.dtype == np.float32
    assert high[:, 3].min() == 0.0 and high[:, 3].max() == 1.0


def test_a_model_whose_hash_does_not_match_its_card_is_refused(tmp_path):
    model = tmp_path / "m.onnx"
    model.write_bytes(b"not a model")
    model.with_suffix(".json").write_text(json.dumps({"sha256": "0" * 64, "config": {}}))
    with pytest.raises(ModelFileError, match="sha256"):
        CompletionModel.load(model)
    with pytest.raises(ModelFileError, match="missing"):
        CompletionModel.load(tmp_path / "absent.onnx")


def test_bundled_model_completes_a_cropped_building():
    path = default_model_path()
    if not path.exists():
        pytest.skip(f"no bundled model at {path} (train and export one: training/train.py, training/export.py)")
    from o3d_building import synthetic

    model = CompletionModel.load(path)
    building = synthetic.make_building("gable", seed=2_000_123)
    scan = synthetic.sample_surface(building, 4000, seed=0, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=0)
    completed = np.asarray(complete(kept.points, model).points)
    added = completed[len(kept):]
    assert len(added) == model.card["config"]["n_fine"]
    # The predicted points lie nearer the missing region than the kept points do on average.
    from scipy.spatial import cKDTree

    to_missing = cKDTree(removed.points).query(added)[0].mean()
    kept_to_missing = cKDTree(removed.points).query(kept.points)[0].mean()
    assert to_missing < kept_to_missing


def test_the_model_is_loaded_once_a_process():
    from o3d_building.completion.network import predict_missing

    path = default_model_path()
    if not path.exists():
        pytest.skip(f"no bundled model at {path}")
    first = CompletionModel.load(path)
    assert CompletionModel.load(path) is first
    rng = np.random.default_rng(0)
    cloud = rng.uniform(0, 10, (20000, 3))
    out = predict_missing(cloud, path)  # a path goes through the same cache
    assert out.shape == (first.card["config"]["n_fine"], 3)
    assert np.isfinite(out).all()
    assert np.array_equal(out, predict_missing(cloud, first))


def test_several_draws_are_the_single_draws_of_their_seeds_in_one_batch():
    from o3d_building import synthetic
    from o3d_building.completion.network import predict_missing

    path = default_model_path()
    if not path.exists():
        pytest.skip(f"no bundled model at {path}")
    model = CompletionModel.load(path)
    n = model.card["config"]["n_fine"]
    building = synthetic.make_building("hip", seed=2_000_321)
    kept, _ = synthetic.crop_viewpoint(synthetic.sample_surface(building, 4000, seed=0, include_ground=False), 0.25, seed=0)
    together = predict_missing(kept.points, model, seed=4, draws=3)
    assert together.shape == (3 * n, 3)
    for k in range(3):
        np.testing.assert_allclose(together[k * n:(k + 1) * n], predict_missing(kept.points, model, seed=4 + k), atol=1e-4)
    # Another sampling of the input moves the network's points: the draws are not copies.
    assert np.abs(together[:n] - together[n:2 * n]).max() > 0.01
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="draws"):
            predict_missing(kept.points, model, draws=bad)


def test_the_airborne_model_knows_held_out_real_roofs_better_than_the_synthetic_one():
    """The first six held-out buildings of Building3D and of City3D (the airborne model trained
    on the tuning halves only) with 300 points or more, each cropped by 25% from each of
    PF-Net's five viewpoints: the airborne model's points lie nearer the true missing points
    (mean distance over the building's diagonal) than those of the model trained on synthetic
    buildings, on average and on most crops (measured: 0.050 against 0.069, 67% of 55 crops)."""
    import o3d_building as ob
    from scipy.spatial import cKDTree

    from o3d_building import synthetic
    from o3d_building.completion.network import AIRBORNE_MODEL, predict_missing

    from .conftest import shared_folder

    if not default_model_path(AIRBORNE_MODEL).exists() or not default_model_path().exists():
        pytest.skip("no bundled models")
    airborne = CompletionModel.load(default_model_path(AIRBORNE_MODEL))
    assert airborne.card["config"]["real_roofs"] > 0
    b3d = sorted((shared_folder("building3d") / "xyz").glob("*.xyz"))
    city = sorted(shared_folder("city3d").glob("*.ply"))
    held_out = b3d[len(b3d) // 2:][:6] + city[len(city) // 2:][:6]
    trained_on = set(airborne.card["real_roof_files"]["train"]) | set(airborne.card["real_roof_files"]["val"])
    assert not trained_on & {f"{p.parent.name}/{p.name}" if p.parent.name == "city3d" else f"building3d/xyz/{p.name}" for p in held_out}
    ours, synthetic_model = [], []
    for path in held_out:
        points = np.asarray(ob.read_point_cloud(str(path)).points)
        if len(points) < 300:
            continue
        diagonal = np.linalg.norm(np.ptp(points, axis=0))
        scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
        for view in range(5):
            kept, removed = synthetic.crop_viewpoint(scan, 0.25, viewpoints=synthetic.PFNET_VIEWPOINTS[view:view + 1])
            tree = cKDTree(removed.points)
            ours.append(tree.query(predict_missing(kept.points, airborne))[0].mean() / diagonal)
            synthetic_model.append(tree.query(predict_missing(kept.points, None))[0].mean() / diagonal)
    ours, synthetic_model = np.array(ours), np.array(synthetic_model)
    assert len(ours) >= 40
    assert ours.mean() < 0.85 * synthetic_model.mean() and np.mean(ours < synthetic_model) > 0.55
