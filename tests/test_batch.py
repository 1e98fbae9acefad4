import importlib.util
import json

import pytest

from o3d_building import samples
from o3d_building.batch import reconstruct_files
from o3d_building.cli import main
from o3d_building.errors import MissingDependencyError


@pytest.fixture()
def inputs(tmp_path):
    bad = tmp_path / "broken.xyz"
    bad.write_text("1 2 3\n")
    return [samples.path("gable"), samples.path("hip"), bad]


@pytest.mark.parametrize("workers", [1, 2])
def test_every_file_gets_a_model_or_a_reported_error(inputs, tmp_path, workers):
    items = reconstruct_files(inputs, tmp_path / "out", workers=workers)
    assert [item.ok for item in items] == [True, True, False]
    assert "EmptyInputError" in items[2].message and items[2].output is None
    for item in items[:2]:
        assert item.output.endswith(".obj") and "watertight" in item.message
        assert (tmp_path / "out" / (samples.path("gable").stem + ".obj")).stat().st_size > 0


def test_cityjson_batch_names_each_building_by_its_file(inputs, tmp_path):
    items = reconstruct_files(inputs[:2], tmp_path / "cj", fmt=".city.json", epsg=7415)
    document = json.loads(open(items[1].output).read())
    assert list(document["CityObjects"]) == [samples.path("hip").stem]


def test_dask_engine_runs_or_names_its_extra(inputs, tmp_path):
    if importlib.util.find_spec("dask") is None:
        with pytest.raises(MissingDependencyError, match=r"o3d_building\[dask\]"):
            reconstruct_files(inputs[:1], tmp_path / "d", engine="dask")
    else:
        items = reconstruct_files(inputs[:2], tmp_path / "d", engine="dask", workers=2)
        assert all(item.ok for item in items)


def test_bad_format_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="fmt must be one of"):
        reconstruct_files([], tmp_path, fmt=".stl")


def test_batch_command_reads_a_folder_and_counts_failures(inputs, tmp_path, capsys):
    folder = inputs[2].parent
    (folder / "gable.ply").write_bytes(samples.path("gable").read_bytes())
    assert main(["batch", str(folder), "-o", str(tmp_path / "cli")]) == 1  # broken.xyz fails
    out = capsys.readouterr().out
    assert "1/2 buildings reconstructed" in out and "FAILED" in out


def test_summary_csv_lists_every_building_failed_ones_with_their_error(inputs, tmp_path):
    import csv

    from o3d_building.batch import SUMMARY_COLUMNS

    reconstruct_files(inputs, tmp_path / "out")
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert [r["status"] for r in rows] == ["ok", "ok", "failed"]
    assert "EmptyInputError" in rows[2]["error"] and rows[0]["error"] == ""
    assert int(rows[0]["faces"]) >= 5 and float(rows[0]["volume"]) > 0 and float(rows[0]["rms"]) < 0.2


def test_an_unexpected_error_inside_one_building_is_isolated(inputs, tmp_path, monkeypatch):
    """A stand-in that raises from inside the reader for one file (not our error type)."""
    import o3d_building.io as io_module

    real = io_module.read_point_cloud

    def flaky(path, *args, **kwargs):
        if "hip" in str(path):
            raise RuntimeError("simulated crash inside a dependency")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(io_module, "read_point_cloud", flaky)
    items = reconstruct_files(inputs, tmp_path / "out")
    assert [item.ok for item in items] == [True, False, False]
    assert "unexpected RuntimeError" in items[1].message
