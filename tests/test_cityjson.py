import json
from collections import Counter

import numpy as np
import pytest

import o3d_building as ob
from o3d_building.io.cityjson import to_cityjson, write_cityjson

from .conftest import SHARED_DATA

SCHEMA = SHARED_DATA.parent / "schemas" / "cityjson-2.0" / "cityjson.min.schema.json"


@pytest.fixture(scope="module")
def gable_result():
    return ob.reconstruct(ob.samples.load("gable"), return_result=True)


def _decoded(document):
    scale = np.array(document["transform"]["scale"])
    translate = np.array(document["transform"]["translate"])
    return np.array(document["vertices"], dtype=np.float64) * scale + translate


def _solid_volume(document):
    vertices = _decoded(document)
    (building,) = document["CityObjects"].values()
    shell = building["geometry"][0]["boundaries"][0]
    volume = 0.0
    for surface in shell:
        area_vector = np.zeros(3)
        for ring in surface:
            p = vertices[ring]
            area_vector += 0.5 * np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
        volume += vertices[surface[0][0]] @ area_vector / 3.0
    return volume


def test_gable_exports_a_closed_outward_solid_with_semantics(gable_result):
    document = to_cityjson(gable_result, epsg=7415)
    (building,) = document["CityObjects"].values()
    geometry = building["geometry"][0]
    shell = geometry["boundaries"][0]
    assert geometry["type"] == "Solid" and len(shell) == len(gable_result.polygons)
    surfaces = [geometry["semantics"]["surfaces"][v]["type"] for v in geometry["semantics"]["values"][0]]
    assert Counter(surfaces) == Counter({"roof": "RoofSurface", "wall": "WallSurface", "ground": "GroundSurface"}[p.label]
                                        for p in gable_result.polygons)
    # Closed and consistently oriented: every directed edge is matched by its reverse.
    edges = Counter((r[k], r[(k + 1) % len(r)]) for surface in shell for r in surface for k in range(len(r)))
    assert all(edges[(b, a)] == count for (a, b), count in edges.items())
    # Outward: the signed volume of the rings is the model's volume.
    assert _solid_volume(document) == pytest.approx(gable_result.volume, rel=1e-3)


def test_document_validates_against_the_cityjson_schema(gable_result):
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    if not SCHEMA.exists():
        pytest.skip(f"CityJSON schema {SCHEMA} is absent (it lives beside the project, not in it)")
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft7Validator(schema).validate(to_cityjson(gable_result, epsg=7415))


def test_projected_coordinates_survive_to_the_millimetre(gable_result, tmp_path):
    shift = np.array([541234.567, 6589012.345, 12.0])
    cloud = np.asarray(ob.samples.load("gable").points) + shift
    result = ob.reconstruct(cloud, return_result=True)
    path = write_cityjson(result, tmp_path / "gable.city.json", epsg=3301)
    document = json.loads(path.read_text())
    decoded = _decoded(document)
    corners = np.concatenate([p.outer for p in result.polygons])
    gap = np.abs(decoded[:, None, :] - corners[None, :, :]).max(axis=2).min(axis=0)
    assert gap.max() <= 0.0005 + 1e-9
    assert document["metadata"]["referenceSystem"].endswith("/3301")


def test_cityjson_says_how_much_of_the_outline_scanned_walls_stand_on(gable_result):
    attributes = to_cityjson(gable_result)["CityObjects"]["building"]["attributes"]
    assert attributes["o3d_building_walls_seen_share"] == round(gable_result.walls.seen_share, 3) > 0.9
    assert attributes["o3d_building_hole_share"] == 0.0
    from o3d_building import synthetic

    # test_walls.py's cropped gable, whose outline has a hole's edges
    building = synthetic.make_building("gable", seed=3_000_250, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 15000, seed=3_000_250, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=3_000_250)
    cropped = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True)
    attributes = to_cityjson(cropped)["CityObjects"]["building"]["attributes"]
    assert attributes["o3d_building_hole_share"] == round(cropped.walls.hole_share, 3) > 0.0
    assert attributes["o3d_building_walls_seen_share"] < 0.95


def test_cityjson_says_how_much_of_its_points_outline_the_model_builds_on(gable_result):
    attributes = to_cityjson(gable_result)["CityObjects"]["building"]["attributes"]
    assert attributes["o3d_building_outline_area_m2"] == round(gable_result.walls.outline_area, 2) > 0
    # A complete gable's model covers its points' outline (grown by the edge margin: 0.9-1.0).
    assert 0.9 <= attributes["o3d_building_outline_fill"] == round(gable_result.outline_fill, 3) <= 1.05
    assert 0.0 <= attributes["o3d_building_unobserved_share"] == round(gable_result.unobserved, 3) < 0.05


def test_cityjson_says_how_far_the_airborne_completion_reaches_beyond_the_footprint(gable_result):
    """The share `"auto"` measured (`ReconstructionResult.completion_outside`), where it measured
    one: the sample gable has walls, so none; an airborne model's share is written rounded."""
    from dataclasses import replace

    assert np.isnan(gable_result.completion_outside)
    assert "o3d_building_completion_outside" not in to_cityjson(gable_result)["CityObjects"]["building"]["attributes"]
    measured = replace(gable_result, completion_outside=0.12345, flags=["completion_extends"])
    attributes = to_cityjson(measured)["CityObjects"]["building"]["attributes"]
    assert attributes["o3d_building_completion_outside"] == 0.123
    assert attributes["o3d_building_flags"] == ["completion_extends"] and attributes["status"] == "doubtful"


def test_cityjson_says_whether_the_selection_was_solved_to_optimality(gable_result):
    from dataclasses import replace

    assert to_cityjson(gable_result)["CityObjects"]["building"]["attributes"]["o3d_building_selection"] == "optimal"
    stopped = replace(gable_result, solver=replace(gable_result.solver, status="time_limit"))
    assert to_cityjson(stopped)["CityObjects"]["building"]["attributes"]["o3d_building_selection"] == "time_limit"


def test_cityjson_of_a_model_that_explains_little_says_so(gable_result):
    """A result the caller asked for and writes all the same is marked as `reconstruct` alone
    would have refused it."""
    from dataclasses import replace

    little = replace(gable_result, flags=["misses_points", "explains_little"])
    attributes = to_cityjson(little)["CityObjects"]["building"]["attributes"]
    assert attributes["status"] == "explains little" and "explains_little" in attributes["o3d_building_flags"]
    assert to_cityjson(gable_result)["CityObjects"]["building"]["attributes"]["status"] == "ok"


def test_empty_model_is_a_clear_error():
    with pytest.raises(ValueError, match="no polygons"):
        to_cityjson([])


def test_cityjson_says_which_faces_rest_on_predicted_points_and_validates(tmp_path):
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    import o3d_building as ob
    from o3d_building import synthetic
    from o3d_building.completion.network import farthest_point_sample

    if not SCHEMA.exists():
        pytest.skip(f"CityJSON schema {SCHEMA} is absent (it lives beside the project, not in it)")
    building = synthetic.make_building("gable", seed=3_000_001, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 12000, seed=1, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=1)
    result = ob.reconstruct(kept.points, return_result=True, predicted=removed.points[farthest_point_sample(removed.points, 256, 0)])
    document = ob.to_cityjson(result, epsg=3301)
    building_json = document["CityObjects"]["building"]
    surfaces = building_json["geometry"][0]["semantics"]["surfaces"]
    assert len(surfaces) == len(result.polygons)
    shares = [s["o3d_building_predicted_share"] for s in surfaces]
    assert max(shares) > 0.5 and min(shares) < 0.5
    attributes = building_json["attributes"]
    assert attributes["o3d_building_predicted_faces"] == result.predicted_faces >= 1
    assert attributes["o3d_building_predictions_given"] == 256 >= attributes["o3d_building_predictions_kept"] == result.predictions_kept
    assert attributes["o3d_building_predictions_as_walls"] == 0  # the true points are as precise as a scan
    assert "o3d_building_roof_cut_top" not in attributes
    jsonschema.Draft7Validator(json.loads(SCHEMA.read_text())).validate(document)


def test_cityjson_says_when_the_walls_tops_were_a_cut():
    """A shed cropped 40% from above, completed by points over its cut wall tops: the roof is
    the completion's, and the CityJSON says so."""
    import o3d_building as ob
    from o3d_building import synthetic
    from o3d_building.completion.network import farthest_point_sample

    seed = 3_000_151
    building = synthetic.make_building("shed", seed=seed, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, "viewpoint", seed=seed, fraction=0.4)
    result = ob.reconstruct(kept.points, return_result=True, predicted=removed.points[farthest_point_sample(removed.points, 256, 0)])
    attributes = ob.to_cityjson(result)["CityObjects"]["building"]["attributes"]
    assert attributes["o3d_building_roof_cut_top"] is True


def test_two_processes_write_byte_identical_files(tmp_path):
    # Same input and seed in two fresh interpreters (different hash seeds): the same OBJ and
    # CityJSON bytes. `timed=False` leaves out the one attribute that is a measurement.
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = (
        "import sys, numpy as np, o3d_building as ob\n"
        "out = sys.argv[1]\n"
        "cloud = np.asarray(ob.samples.load('airborne_gable').points) + [85000.0, 446000.0, 0.0]\n"
        "result = ob.reconstruct(cloud, return_result=True)\n"
        "ob.write_mesh(result.mesh, out + '/model.obj')\n"
        "ob.write_cityjson(result, out + '/model.city.json', epsg=7415, timed=False)\n"
    )
    root = Path(__file__).resolve().parents[1]
    outputs = []
    for run, hash_seed in enumerate(("1", "2")):
        folder = tmp_path / f"run{run}"
        folder.mkdir()
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        subprocess.run([sys.executable, "-c", script, str(folder)], check=True, cwd=root, env=env, timeout=300)
        outputs.append({name: (folder / name).read_bytes() for name in ("model.obj", "model.city.json")})
    assert outputs[0] == outputs[1]
    assert b'"seconds"' not in outputs[0]["model.city.json"]


def test_a_face_pointing_down_over_another_part_is_written_as_an_outer_ceiling(gable_result):
    """`polygons.label_for_normal`'s ``"ceiling"`` is CityJSON's OuterCeilingSurface, listed only
    where a model has one; the document still validates."""
    import copy

    from o3d_building.geometry.polygons import Polygon

    plain = to_cityjson(gable_result, epsg=7415)
    (building,) = plain["CityObjects"].values()
    assert [s["type"] for s in building["geometry"][0]["semantics"]["surfaces"]] == ["RoofSurface", "WallSurface", "GroundSurface"]
    raised = copy.copy(gable_result)
    raised.polygons = [Polygon(p.outer, p.holes, p.normal, "ceiling" if p.label == "ground" else p.label) for p in gable_result.polygons]
    document = to_cityjson(raised, epsg=7415)
    (building,) = document["CityObjects"].values()
    geometry = building["geometry"][0]
    types = [geometry["semantics"]["surfaces"][v]["type"] for v in geometry["semantics"]["values"][0]]
    assert "OuterCeilingSurface" in types and "GroundSurface" not in types
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    if SCHEMA.exists():
        jsonschema.Draft7Validator(json.loads(SCHEMA.read_text())).validate(document)
