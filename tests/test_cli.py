import numpy as np

from o3d_building.cli import main
from o3d_building.geometry.polygons import manifold_check


def test_sample_summary(capsys):
    assert main(["sample", "gable"]) == 0
    out = capsys.readouterr().out
    assert "gable building" in out and "7 faces" in out


def test_sample_listing(capsys):
    assert main(["sample"]) == 0
    assert "airborne_gable" in capsys.readouterr().out


def test_demo_reconstructs_the_bundled_sample(capsys, tmp_path):
    assert main(["demo", "gable", "-o", str(tmp_path / "gable.obj")]) == 0
    out = capsys.readouterr().out
    assert "watertight" in out and "NOT" not in out
    assert (tmp_path / "gable.obj").stat().st_size > 0


def test_reconstruct_command_writes_the_model_and_one_summary_line(capsys, tmp_path):
    from o3d_building import samples
    from o3d_building.io.clouds import read_mesh

    out_path = tmp_path / "model.ply"
    assert main(["reconstruct", str(samples.path("hip")), "-o", str(out_path)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(lines) == 1 and "9 faces" in lines[0]
    model = read_mesh(out_path)
    assert model.is_edge_manifold(allow_boundary_edges=False) and model.is_vertex_manifold()
    assert manifold_check(np.asarray(model.vertices), np.asarray(model.triangles))[0] == "NoError"


def test_reconstruct_command_reports_bad_input_without_a_traceback(capsys, tmp_path):
    bad = tmp_path / "bad.xyz"
    bad.write_text("1 2\n")
    assert main(["reconstruct", str(bad), "-o", str(tmp_path / "m.obj")]) == 2
    assert "error" in capsys.readouterr().err


def test_reconstruct_command_writes_cityjson(capsys, tmp_path):
    import json

    from o3d_building import samples

    out_path = tmp_path / "hip.city.json"
    assert main(["reconstruct", str(samples.path("hip")), "-o", str(out_path), "--epsg", "7415"]) == 0
    document = json.loads(out_path.read_text())
    assert document["type"] == "CityJSON" and document["version"] == "2.0"
    (building,) = document["CityObjects"].values()
    assert len(building["geometry"][0]["boundaries"][0]) == 9
    assert document["metadata"]["referenceSystem"].endswith("/7415")


def test_reconstruct_takes_a_file_of_predicted_points(tmp_path, capsys):

    from o3d_building import synthetic
    from o3d_building.cli import main
    from o3d_building.completion.network import farthest_point_sample
    from o3d_building.io.clouds import write_point_cloud

    building = synthetic.make_building("gable", seed=3_000_001)
    scan = synthetic.sample_surface(building, 12000, seed=1, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=1)
    write_point_cloud(kept.points, tmp_path / "scan.ply")
    write_point_cloud(removed.points[farthest_point_sample(removed.points, 256, 0)], tmp_path / "pred.ply")
    assert main(["reconstruct", str(tmp_path / "scan.ply"), "--predicted", str(tmp_path / "pred.ply"), "-o", str(tmp_path / "m.obj")]) == 0
    assert "mainly on predicted points" in capsys.readouterr().out


def test_reconstruct_takes_a_bundled_completion_model_by_name(capsys, tmp_path):
    from o3d_building import samples
    from o3d_building.completion.network import AIRBORNE_MODEL, bundled_model, default_model_path

    if not default_model_path(AIRBORNE_MODEL).exists():
        import pytest

        pytest.skip("no bundled airborne model")
    assert bundled_model("cpu_roof") == bundled_model("cpu_roof.onnx") == str(default_model_path(AIRBORNE_MODEL))
    out_path = tmp_path / "gable.obj"
    args = ["reconstruct", str(samples.path("airborne_gable")), "-o", str(out_path), "--complete", "--completion-model", "cpu_roof"]
    assert main(args) == 0 and out_path.stat().st_size > 0
    assert main(["reconstruct", str(samples.path("gable")), "-o", str(out_path), "--completion-model", "no_such_model"]) == 2
    err = capsys.readouterr().err
    assert "no_such_model" in err and "cpu_roof" in err and "Traceback" not in err
