import importlib.util
import json

import pytest

from o3d_building import samples
from o3d_building.city.batch import reconstruct_files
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


def test_a_closed_model_that_explains_little_is_a_failed_building_with_no_file(inputs, tmp_path):
    from o3d_building import ReconstructionConfig
    from o3d_building.reconstruction.quality import QualityGate

    # A gate every model fails stands in for a near-empty box.
    items = reconstruct_files(inputs[:1], tmp_path / "out", config=ReconstructionConfig(quality=QualityGate(min_explained=1.01)))
    assert not items[0].ok and items[0].output is None and "explains too few" in items[0].message
    assert not (tmp_path / "out" / (samples.path("gable").stem + ".obj")).exists()


def test_cityjson_batch_names_each_building_by_its_file(inputs, tmp_path):
    items = reconstruct_files(inputs[:2], tmp_path / "cj", fmt=".city.json", epsg=7415)
    document = json.loads(open(items[1].output).read())
    assert list(document["CityObjects"]) == [samples.path("hip").stem]


def test_dask_local_cluster_gives_the_process_engine_s_files(inputs, tmp_path):
    if importlib.util.find_spec("distributed") is None:
        with pytest.raises(MissingDependencyError, match=r"o3d_building\[dask\]"):
            reconstruct_files(inputs[:1], tmp_path / "d", engine="dask")
        return
    dask_items = reconstruct_files(inputs, tmp_path / "dask", engine="dask", workers=2)
    process_items = reconstruct_files(inputs, tmp_path / "process", workers=2)
    assert [i.status for i in dask_items] == [i.status for i in process_items] == ["ok", "ok", "failed"]
    for a, b in zip(dask_items[:2], process_items[:2]):
        assert open(a.output, "rb").read() == open(b.output, "rb").read()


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

    from o3d_building.city.batch import SUMMARY_COLUMNS

    reconstruct_files(inputs, tmp_path / "out")
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert [r["status"] for r in rows] == ["ok", "ok", "failed"]
    assert "EmptyInputError" in rows[2]["error"] and rows[0]["error"] == ""
    assert int(rows[0]["faces"]) >= 5 and float(rows[0]["volume"]) > 0 and float(rows[0]["rms"]) < 0.2


def flaky_reader(path):
    """A stand-in reader (module-level, so that the worker processes can import it): it raises
    from inside for the hip, dies for "crash", hangs for "hang"."""
    import os
    import time

    from o3d_building.io.clouds import read_point_cloud

    name = str(path)
    if "hip" in name:
        raise RuntimeError("simulated crash inside a dependency")
    if "crash" in name:
        os._exit(3)  # the worker process dies, as from a segfault in a C extension
    if "hang" in name:
        time.sleep(3600)
    return read_point_cloud(path)


def interrupted_reader(path):
    from o3d_building.io.clouds import read_point_cloud

    if "hip" in str(path):
        raise KeyboardInterrupt
    return read_point_cloud(path)


def test_an_unexpected_error_inside_one_building_is_isolated(inputs, tmp_path):
    items = reconstruct_files(inputs, tmp_path / "out", reader=flaky_reader)
    assert [item.ok for item in items] == [True, False, False]
    assert "unexpected RuntimeError" in items[1].message


def test_a_hanging_and_a_dying_building_are_stopped_reported_and_replaced(inputs, tmp_path, capsys):
    import csv

    folder = inputs[0].parent
    hang, crash = tmp_path / "hang.ply", tmp_path / "crash.ply"
    for path in (hang, crash):
        path.write_bytes(samples.path("gable").read_bytes())
    sources = [hang, inputs[0], crash, inputs[1], samples.path("L")]
    items = reconstruct_files(sources, tmp_path / "out", workers=2, time_limit=6, reader=flaky_reader, progress=True)
    assert [item.status for item in items] == ["timeout", "ok", "crashed", "failed", "ok"]
    assert "time limit of 6 s" in items[0].message and "exit code 3" in items[2].message
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert [r["status"] for r in rows] == ["timeout", "ok", "crashed", "failed", "ok"]
    assert "building" in capsys.readouterr().err  # the progress bar
    assert folder.exists()


def test_summary_after_ctrl_c_holds_what_finished(inputs, tmp_path):
    import csv

    with pytest.raises(KeyboardInterrupt):
        reconstruct_files(inputs, tmp_path / "out", time_limit=None, reader=interrupted_reader)
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert [r["status"] for r in rows] == ["ok"]


def test_resume_keeps_valid_outputs_and_redoes_broken_ones(inputs, tmp_path):
    out = tmp_path / "out"
    first = reconstruct_files(inputs[:2], out, time_limit=None)
    broken = out / (samples.path("hip").stem + ".obj")
    broken.write_text("not a mesh\n")
    again = reconstruct_files(inputs[:2], out, resume=True, time_limit=None)
    assert [item.status for item in again] == ["resumed", "ok"]
    assert again[0].faces == first[0].faces  # from the earlier summary.csv
    assert broken.stat().st_size > 100


@pytest.mark.parametrize("fmt, merge, name", [(".city.jsonl", False, "buildings.city.jsonl"),
                                               (".city.json", True, "buildings.city.json")])
def test_resume_of_one_file_for_the_folder_keeps_the_buildings_written(inputs, tmp_path, fmt, merge, name):
    import numpy as np

    def building_vertices(path, building):
        """The named building's vertices in metres, from the folder's one file."""
        text = path.read_text()
        if fmt == ".city.jsonl":
            transform = json.loads(text.splitlines()[0])["transform"]
            feature = next(json.loads(line) for line in text.splitlines()[1:] if json.loads(line)["id"] == building)
            ints = feature["vertices"]
        else:
            document = json.loads(text)
            transform = document["transform"]
            boundaries = document["CityObjects"][building]["geometry"][0]["boundaries"]
            ids = sorted({v for shell in boundaries for face in shell for ring in face for v in ring})
            ints = [document["vertices"][v] for v in ids]
        return np.asarray(ints) * transform["scale"] + transform["translate"]

    out = tmp_path / "out"
    gable = samples.path("gable").stem
    first = reconstruct_files(inputs[:1], out, fmt=fmt, merge=merge, time_limit=None)
    assert [item.status for item in first] == ["ok"]
    before = building_vertices(out / name, gable)
    # The hip is new, the broken file fails again; the gable is not reconstructed again.
    again = reconstruct_files(inputs, out, fmt=fmt, merge=merge, resume=True, time_limit=None)
    assert [item.status for item in again] == ["resumed", "ok", "failed"]
    assert again[0].faces == first[0].faces and again[0].output.endswith(name)
    text = (out / name).read_text()
    ids = ([json.loads(line)["id"] for line in text.splitlines()[1:]] if fmt == ".city.jsonl"
           else sorted(json.loads(text)["CityObjects"]))
    assert sorted(ids) == sorted([gable, samples.path("hip").stem])
    # The gable's solid, re-based onto the file's new transform, lies where it did.
    after = building_vertices(out / name, gable)
    np.testing.assert_allclose(np.sort(after, axis=0), np.sort(before, axis=0), atol=1e-6)


def test_cityjsonseq_batch_one_valid_file_for_the_folder(inputs, tmp_path):
    from pathlib import Path as _Path

    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    schemas = _Path(__file__).resolve().parents[2] / "shared" / "schemas" / "cityjson-2.0"
    if not schemas.is_dir():
        pytest.skip(f"CityJSON schemas {schemas} are absent (they live beside the project, not in it)")
    items = reconstruct_files(inputs, tmp_path / "seq", fmt=".city.jsonl", epsg=7415, time_limit=None)
    path = tmp_path / "seq" / "buildings.city.jsonl"
    assert [item.output for item in items] == [str(path), str(path), None]
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    jsonschema.Draft7Validator(json.loads((schemas / "cityjson.min.schema.json").read_text())).validate(lines[0])
    feature_schema = jsonschema.Draft7Validator(json.loads((schemas / "cityjsonfeature.min.schema.json").read_text()))
    for line in lines[1:]:
        feature_schema.validate(line)
    assert [line["id"] for line in lines[1:]] == [samples.path("gable").stem, samples.path("hip").stem]


def test_merged_cityjson_one_valid_file_holding_every_building(inputs, tmp_path):
    from pathlib import Path as _Path

    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    schema = _Path(__file__).resolve().parents[2] / "shared" / "schemas" / "cityjson-2.0" / "cityjson.min.schema.json"
    if not schema.exists():
        pytest.skip(f"CityJSON schema {schema} is absent (it lives beside the project, not in it)")
    items = reconstruct_files(inputs, tmp_path / "m", fmt=".city.json", merge=True, epsg=7415, time_limit=None)
    document = json.loads((tmp_path / "m" / "buildings.city.json").read_text())
    jsonschema.Draft7Validator(json.loads(schema.read_text())).validate(document)
    assert sorted(document["CityObjects"]) == sorted([samples.path("gable").stem, samples.path("hip").stem])
    # Each building's ids point into its own part of the shared vertex list: both solids are
    # as large as when written alone.
    single = reconstruct_files(inputs[:2], tmp_path / "s", fmt=".city.json", time_limit=None)
    for item in single:
        alone = json.loads(open(item.output).read())
        name = next(iter(alone["CityObjects"]))
        ids = {i for shell in alone["CityObjects"][name]["geometry"][0]["boundaries"] for face in shell for ring in face for i in ring}
        merged_ids = {i for shell in document["CityObjects"][name]["geometry"][0]["boundaries"]
                      for face in shell for ring in face for i in ring}
        assert len(ids) == len(merged_ids)
        decode = lambda d, used: sorted(tuple(round(float(v) * d["transform"]["scale"][k] + d["transform"]["translate"][k], 3)  # noqa: E731
                                              for k, v in enumerate(d["vertices"][i])) for i in used)
        assert decode(alone, ids) == decode(document, merged_ids)
    assert items[2].status == "failed"


def test_cjio_reads_the_merged_file(inputs, tmp_path):
    import shutil
    import subprocess

    if shutil.which("cjio") is None:
        pytest.skip("cjio (the test extra) is not installed")
    reconstruct_files(inputs[:2], tmp_path / "m", fmt=".city.json", merge=True, epsg=7415, time_limit=None)
    done = subprocess.run(["cjio", str(tmp_path / "m" / "buildings.city.json"), "info"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Building (2)" in done.stdout and "7415" in done.stdout


def test_the_50_city3d_buildings_and_a_resume_that_redoes_none(tmp_path):
    import csv

    from .conftest import shared_folder

    files = sorted(shared_folder("city3d").glob("*.ply"))
    out = tmp_path / "city3d"
    first = reconstruct_files(files, out, fmt=".city.json", workers=2, epsg=7415)
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == len(files) == 50
    assert sum(item.ok for item in first) >= 48
    again = reconstruct_files(files, out, fmt=".city.json", workers=2, epsg=7415, resume=True)
    ok = [item for item in first if item.ok]
    assert all(item.status == "resumed" for item, earlier in zip(again, first) if earlier.ok)
    assert sum(item.status == "resumed" for item in again) == len(ok)
    assert len(list(csv.DictReader(open(out / "summary.csv")))) == 50
