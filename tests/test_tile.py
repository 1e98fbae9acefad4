"""A tile and footprints in, CityJSONSeq out."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import o3d_building as ob

from o3d_building import synthetic
from o3d_building.cli import main
from o3d_building.city.tile import TileConfig, reconstruct_tile
from o3d_building.io.footprints import read_footprints

SCHEMAS = Path(__file__).resolve().parents[2] / "shared" / "schemas" / "cityjson-2.0"


@pytest.fixture(scope="module")
def tile_files(tmp_path_factory):
    pytest.importorskip("laspy", reason="the las extra (laspy, lazrs) is not installed")
    folder = tmp_path_factory.mktemp("tile")
    tile = synthetic.make_tile(seed=0)
    las = tile.write_las(folder / "tile.laz", epsg=28992)
    footprints = tile.write_footprints(folder / "footprints.geojson")
    # A footprint over no building points inside the tile: it must still get its feature; and
    # one outside the tile, which belongs to another run.
    document = json.loads(footprints.read_text())
    for name, (x, y) in (("empty-yard", (85052, 445995)), ("empty-lot", (85100, 446100))):
        ring = [[x, y], [x + 4, y], [x + 4, y + 4], [x, y + 4], [x, y]]
        document["features"].append({"type": "Feature", "properties": {"identificatie": name, "bouwjaar": 1930},
                                     "geometry": {"type": "Polygon", "coordinates": [ring]}})
    footprints.write_text(json.dumps(document))
    return tile, las, footprints, folder


def _validators():
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra (jsonschema) is not installed")
    if not SCHEMAS.is_dir():
        pytest.skip(f"CityJSON schemas {SCHEMAS} are absent (they live beside the project, not in it)")
    load = lambda name: jsonschema.Draft7Validator(json.loads((SCHEMAS / name).read_text()))  # noqa: E731
    return load("cityjson.min.schema.json"), load("cityjsonfeature.min.schema.json")


def test_tile_to_cityjsonseq_one_valid_feature_a_footprint(tile_files):
    tile, las, footprints, folder = tile_files
    out = folder / "tile.city.jsonl"
    buildings = reconstruct_tile(las, footprints, out, id_field="identificatie")
    assert [b.id for b in buildings] == [f"building-{k}" for k in range(3)] + ["empty-yard"]  # empty-lot: no tile has it
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    header, features = lines[0], lines[1:]
    file_schema, feature_schema = _validators()
    file_schema.validate(header)
    for feature in features:
        feature_schema.validate(feature)
    assert header["metadata"]["referenceSystem"].endswith("/28992")  # from the LAS header's WKT
    assert [f["id"] for f in features] == [b.id for b in buildings]
    scale, translate = np.array(header["transform"]["scale"]), np.array(header["transform"]["translate"])
    for building, truth, feature in zip(buildings, tile.buildings, features):
        assert building.status == "ok"
        city_object = feature["CityObjects"][building.id]
        attributes = city_object["attributes"]
        assert attributes["faces"] == truth.n_polygons
        assert attributes["o3d_building_volume_m3"] == pytest.approx(truth.volume, rel=0.02)
        # The ground came from the ground-class points around (z = 0 in the tile).
        assert abs(attributes["b3_h_maaiveld"]) < 0.1
        assert attributes["rmse"] < 0.1 and attributes["points"] > 1000
        assert attributes["b3_h_dak_min"] <= attributes["b3_h_dak_50p"] <= attributes["b3_h_dak_70p"] <= attributes["b3_h_dak_max"]
        assert attributes["b3_h_dak_max"] == pytest.approx(truth.vertices[:, 2].max(), abs=0.1)
        # Vertices decode into the tile's frame under the shared transform.
        decoded = np.array(feature["vertices"]) * scale + translate
        np.testing.assert_allclose(decoded.min(axis=0)[:2], truth.vertices.min(axis=0)[:2], atol=0.15)
    empty = features[-1]["CityObjects"]["empty-yard"]
    assert buildings[-1].status == "failed" and "building points" in empty["attributes"]["o3d_building_error"]
    assert empty["geometry"][0]["lod"] == "0" and empty["geometry"][0]["type"] == "MultiSurface"
    assert empty["attributes"]["bouwjaar"] == 1930  # the footprint's fields are carried


def test_a_model_that_explains_little_is_written_as_its_footprint(tile_files):
    from o3d_building import ReconstructionConfig
    from o3d_building.reconstruction.quality import QualityGate

    _, las, footprints, folder = tile_files
    # A gate every model fails stands in for a near-empty box.
    buildings = reconstruct_tile(las, footprints, folder / "little.city.jsonl", id_field="identificatie",
                                 reconstruction=ReconstructionConfig(quality=QualityGate(min_explained=1.01)))
    assert [b.status for b in buildings[:3]] == ["explains little"] * 3
    _, feature_schema = _validators()
    for building in buildings[:3]:
        feature_schema.validate(building.feature)
        city_object = building.feature["CityObjects"][building.id]
        assert city_object["geometry"][0]["lod"] == "0" and "explains" in city_object["attributes"]["o3d_building_error"]
        # Its LoD 2.2 is its LoD 1.2 block, said so (roofer's lod11_fallback).
        assert [g["lod"] for g in city_object["geometry"]] == ["0", "2.2", "1.2", "1.3"]
        vertices = np.array(building.feature["vertices"])
        fallback, block = (vertices[np.ravel(city_object["geometry"][k]["boundaries"])] for k in (1, 2))
        np.testing.assert_array_equal(fallback, block)
        assert city_object["attributes"]["o3d_building_extrusion_mode"] == "lod12_fallback"
    without = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(fallback=False),
                               reconstruction=ReconstructionConfig(quality=QualityGate(min_explained=1.01)))
    for building in without[:3]:
        city_object = building.feature["CityObjects"][building.id]
        assert [g["lod"] for g in city_object["geometry"]] == ["0", "1.2", "1.3"]
        assert city_object["attributes"]["o3d_building_extrusion_mode"] == "skip"


def test_a_footprint_with_too_few_points_for_a_model_still_gets_its_blocks(tile_files):
    """Too few points to reconstruct (here every footprint, by a huge `min_points`) is not too
    few for a height: the blocks and the LoD 2.2 fallback come from the points' heights, as
    roofer's do; the empty yard, with none, is skipped."""
    tile, las, footprints, _ = tile_files
    buildings = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(min_points=10**6))
    _, feature_schema = _validators()
    for building in buildings:
        feature_schema.validate(building.feature)
        city_object = building.feature["CityObjects"][building.id]
        assert building.status == "failed" and "needed" in city_object["attributes"]["o3d_building_error"]
        lods = [g["lod"] for g in city_object["geometry"]]
        empty = building.id.startswith("empty")
        assert lods == (["0"] if empty else ["0", "2.2", "1.2", "1.3"])
        assert city_object["attributes"]["o3d_building_extrusion_mode"] == ("skip" if empty else "lod12_fallback")
    for building, truth in zip(buildings, tile.buildings):
        vertices = np.array(building.feature["vertices"]) * 0.001
        block = building.feature["CityObjects"][building.id]["geometry"][2]
        heights = vertices[np.ravel(block["boundaries"]), 2]
        # The tile's ground is at z = 0: the block rises to a roof height of the building's.
        assert 0.5 * truth.vertices[:, 2].max() < heights.max() - heights.min() <= truth.vertices[:, 2].max() + 0.1


def test_tile_command_and_exit_code(tile_files, capsys):
    _, las, footprints, folder = tile_files
    out = folder / "cli.city.jsonl"
    code = main(["tile", str(las), "--footprints", str(footprints), "-o", str(out), "--id-field", "identificatie", "--epsg", "7415"])
    assert code == 1  # the empty yard failed
    assert "empty-yard: failed" in capsys.readouterr().err
    header = json.loads(out.read_text().splitlines()[0])
    assert header["metadata"]["referenceSystem"].endswith("/7415")  # --epsg wins over the header
    assert len(out.read_text().splitlines()) == 5


def test_two_workers_and_a_dask_cluster_give_the_same_features(tile_files):
    _, las, footprints, folder = tile_files
    one = reconstruct_tile(las, footprints, id_field="identificatie")
    runs = [reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(workers=2))]
    try:
        import distributed  # noqa: F401
    except ImportError:
        pass  # the dask extra is not installed: the pool alone
    else:
        runs.append(reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(workers=2, engine="dask")))
    untimed = lambda b: {k: v for k, v in b.feature["CityObjects"][b.id]["attributes"].items() if k != "seconds"}  # noqa: E731
    for other in runs:
        assert [b.id for b in other] == [b.id for b in one]
        for a, b in zip(one, other):
            assert a.status == b.status and a.feature["vertices"] == b.feature["vertices"]
            assert a.feature["CityObjects"][a.id]["geometry"] == b.feature["CityObjects"][b.id]["geometry"]
            assert untimed(a) == untimed(b)


def test_six_houses_on_ground_every_one_closed_within_ten_percent(tmp_path):
    pytest.importorskip("laspy", reason="the las extra (laspy, lazrs) is not installed")
    tile = synthetic.make_tile(("gable", "hip", "flat", "shed", "pyramid", "L"), seed=3)
    las = tile.write_las(tmp_path / "six.laz", epsg=28992)
    footprints = tile.write_footprints(tmp_path / "six.geojson")
    buildings = reconstruct_tile(las, footprints, tmp_path / "six.city.jsonl", id_field="identificatie",
                                 config=TileConfig(workers=2))
    assert len(buildings) == 6
    for building, truth in zip(buildings, tile.buildings):
        attributes = building.feature["CityObjects"][building.id]["attributes"]
        assert building.status == "ok", building.error
        assert attributes["o3d_building_volume_m3"] == pytest.approx(truth.volume, rel=0.10)


def test_repeated_footprint_ids_are_made_unique():
    import shapely

    from o3d_building.city.tile import _unique_ids

    square = shapely.box(0, 0, 1, 1)
    assert [n for n, _ in _unique_ids([("a", square), ("b", square), ("a", square), ("a", square)])] == ["a", "b", "a-2", "a-3"]


def test_a_building_past_the_time_limit_keeps_its_footprint_feature(tile_files):
    from o3d_building.city.tile import _footprint_only

    _, las, footprints, _ = tile_files
    limited = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(time_limit=600.0))
    plain = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(time_limit=None))
    # In a worker with a limit, or in this process without: the same models (the attributes
    # differ by the seconds each took).
    for a, b in zip(limited, plain):
        assert a.status == b.status and a.feature["vertices"] == b.feature["vertices"]
        assert a.feature["CityObjects"][a.id]["geometry"] == b.feature["CityObjects"][b.id]["geometry"]
    # What the pool writes for a building it stopped (the pool itself: tests/test_workers.py).
    from o3d_building.city.tile import _Job

    name, polygon = read_footprints(footprints, "identificatie")[0]
    job = _Job(name, np.zeros((0, 3)), polygon, 0.0, None, np.zeros(3), TileConfig())
    stopped = _footprint_only(job, "timeout", "stopped at the time limit of 600 s", 600.0)
    attributes = stopped.feature["CityObjects"][name]["attributes"]
    assert stopped.status == "timeout" and attributes["status"] == "timeout"
    assert "time limit" in attributes["o3d_building_error"]
    assert stopped.feature["CityObjects"][name]["geometry"][0]["lod"] == "0"


def test_a_corrupt_las_tile_is_a_typed_read_error(tmp_path):
    import shapely

    from o3d_building.errors import PointCloudReadError

    bad = tmp_path / "bad.laz"
    bad.write_bytes(b"LASF" + bytes(300))
    with pytest.raises(PointCloudReadError, match="cannot be read as LAS/LAZ"):
        reconstruct_tile(bad, [("a", shapely.box(0, 0, 10, 10))])


def test_a_stopped_tile_resumes_where_it_stopped(tile_files, monkeypatch):
    """A run writes each building as it finishes (to ``.part``); one stopped part-way, its last
    line cut short, is resumed: only the unfinished buildings run again, and the tile comes out
    as a whole run writes it."""
    from o3d_building.city import tile as tile_module

    _, las, footprints, folder = tile_files
    config = TileConfig(time_limit=None)
    whole = folder / "whole.city.jsonl"
    reconstruct_tile(las, footprints, whole, id_field="identificatie", config=config)
    lines = whole.read_text().splitlines()
    assert not (folder / "whole.city.jsonl.part").exists()
    out = folder / "stopped.city.jsonl"
    Path(f"{out}.part").write_text("\n".join(lines[:3] + [lines[3][:40]]) + "\n")  # two buildings, then a cut line
    ran = []
    building = tile_module._building
    monkeypatch.setattr(tile_module, "_building", lambda job: ran.append(job.name) or building(job))
    resumed = reconstruct_tile(las, footprints, out, id_field="identificatie", config=config, resume=True)
    assert ran == ["building-2", "empty-yard"]
    assert [b.status for b in resumed[:2]] == ["ok", "ok"] and resumed[0].feature == json.loads(lines[1])
    assert out.read_text().splitlines()[:3] == lines[:3]  # the kept buildings, as they were written
    assert [json.loads(line)["id"] for line in out.read_text().splitlines()[1:]] == [json.loads(line)["id"] for line in lines[1:]]
    assert not Path(f"{out}.part").exists() and not Path(f"{out}.part.new").exists()
    # A finished tile resumed runs again only what its time limit stopped.
    stopped = json.loads(lines[2])
    stopped["CityObjects"][stopped["id"]]["attributes"]["status"] = "timeout"
    out.write_text("\n".join([lines[0], lines[1], json.dumps(stopped), *lines[3:]]) + "\n")
    ran.clear()
    reconstruct_tile(las, footprints, out, id_field="identificatie", config=config, resume=True)
    assert ran == [stopped["id"]]


def test_resuming_from_another_tiles_file_is_refused(tile_files, tmp_path):
    from o3d_building.errors import BuildingError

    _, las, footprints, _ = tile_files
    out = tmp_path / "other.city.jsonl"
    out.write_text(json.dumps({"type": "CityJSON", "transform": {"scale": [0.001] * 3, "translate": [1.0, 2.0, 3.0]}}) + "\n")
    with pytest.raises(BuildingError, match="another tile"):
        reconstruct_tile(las, footprints, out, id_field="identificatie", config=TileConfig(time_limit=None), resume=True)


def _split_las(las_path, folder, x_cut):
    """The tile cut in two at ``x_cut``: two LAZ files, each with the other's header CRS."""
    import laspy

    whole = laspy.read(str(las_path))
    x = np.asarray(whole.x)
    paths = []
    for name, keep in (("west", x < x_cut), ("east", x >= x_cut)):
        part = laspy.LasData(whole.header)
        part.points = whole.points[keep]
        path = folder / f"{name}.laz"
        part.write(str(path))
        paths.append(path)
    return paths


def test_several_tiles_give_each_footprint_the_points_of_all_of_them(tile_files, tmp_path):
    """Building 1 stands across the cut: with both tiles (a list, a folder, a glob) it is whole;
    with the west tile alone it is flagged cut by the tile's edge and the east footprint left
    out, or written as 'no points' with `all_footprints`."""
    from o3d_building.city.tile import tile_paths

    tile, las, footprints, _ = tile_files
    west, east = _split_las(las, tmp_path, 85035.0)
    whole = {b.id: b for b in reconstruct_tile(las, footprints, id_field="identificatie")}
    for given in ([west, east], tmp_path, str(tmp_path / "*.laz")):
        assert tile_paths(given) == [east.resolve(), west.resolve()]
        both = {b.id: b for b in reconstruct_tile(given, footprints, id_field="identificatie")}
        assert both.keys() == whole.keys()
        for name in whole:
            assert both[name].feature["CityObjects"][name]["geometry"] == whole[name].feature["CityObjects"][name]["geometry"]
    alone = {b.id: b for b in reconstruct_tile(west, footprints, id_field="identificatie")}
    assert "building-0" in alone and "building-2" not in alone and "empty-lot" not in alone
    cut = alone["building-1"].feature["CityObjects"]["building-1"]["attributes"]
    assert cut["o3d_building_cut_by_tile_edge"] is True and "building-0" in alone
    assert "o3d_building_cut_by_tile_edge" not in alone["building-0"].feature["CityObjects"]["building-0"]["attributes"]
    if alone["building-1"].status != "failed":
        assert "cut_by_tile_edge" in cut["o3d_building_flags"] and alone["building-1"].status == "doubtful"
    every = {b.id: b for b in reconstruct_tile(west, footprints, id_field="identificatie",
                                                config=TileConfig(all_footprints=True))}
    assert every["building-2"].status == "no points" and every["empty-lot"].status == "no points"


def test_tiles_in_two_crss_are_refused(tile_files, tmp_path):
    tile, las, footprints, _ = tile_files
    other = tile.write_las(tmp_path / "other.laz", epsg=7415)
    with pytest.raises(ob.BuildingError, match="coordinate reference systems"):
        reconstruct_tile([las, other], footprints, id_field="identificatie")


def test_each_building_gets_its_lod_1_2_and_1_3_blocks_and_the_footprint_s_fields_as_asked(tile_files):
    _, las, footprints, _ = tile_files
    default = reconstruct_tile(las, footprints, id_field="identificatie")
    for building in default:
        city_object = building.feature["CityObjects"][building.id]
        lods = [g["lod"] for g in city_object["geometry"]]
        assert lods == (["2.2", "1.2", "1.3"] if building.status == "ok" else ["0"])
        # The empty yard has no points to give a block its height.
        assert city_object["attributes"]["o3d_building_extrusion_mode"] == ("standard" if building.status == "ok" else "skip")
        assert city_object["attributes"]["bouwjaar"] == 1930 if building.id.startswith("empty") else True
    block = default[0].feature["CityObjects"][default[0].id]
    solid = block["geometry"][1]
    assert solid["type"] == "Solid" and block["attributes"]["o3d_building_lod12_height"] == "b3_h_dak_70p"
    assert block["geometry"][2]["type"] == "CompositeSolid"
    scale, vertices = 0.001, np.array(default[0].feature["vertices"])
    tops = {float(vertices[ring[0], 2]) * scale for surface in solid["boundaries"][0] for ring in surface}
    assert len(tops) == 2  # a flat block: its ground and its roof height
    only = reconstruct_tile(las, footprints, id_field="identificatie",
                            config=TileConfig(lods=("1.2",), attributes=("bouwjaar",)))
    for building in only:
        city_object = building.feature["CityObjects"][building.id]
        assert all(g["lod"] in ("0", "1.2") for g in city_object["geometry"])
        assert "identificatie" not in city_object["attributes"]
    bare = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(attributes=False))
    assert all("bouwjaar" not in b.feature["CityObjects"][b.id]["attributes"] for b in bare)
    with pytest.raises(ValueError, match="lods"):
        TileConfig(lods=("1.4",))


@pytest.mark.data
@pytest.mark.slow
def test_the_amsterdam_tile_pair_gives_every_footprint_it_covers_a_valid_feature():
    """Two real AHN tiles and 31 BAG footprints: the 22 footprints the tiles cover each get a
    schema-valid feature (9 lie on neither tile and are left out); those the tiles' edges cut
    are flagged so, the others not; the BAG fields ride on each Building."""
    from .conftest import shared_folder

    folder = shared_folder("amsterdam_tiles")
    # Selections given the time to finish: at the default limits two of the whole buildings
    # (14, 21) come back doubtful on a loaded or slower machine (a completion pass or the
    # restricted arrangement stopped at its limit), and the test would say how fast it ran.
    config = ob.ReconstructionConfig()
    unhurried = replace(config, select=replace(config.select, time_limit=60.0),
                        search=replace(config.search, early_seconds=60.0, improve_seconds=60.0),
                        completion_policy=replace(config.completion_policy, select_seconds=60.0))
    buildings = reconstruct_tile(folder / "*.laz", folder / "bag_footprints.geojson", config=TileConfig(time_limit=None, workers=2),
                                 reconstruction=unhurried)
    assert len(buildings) == 22
    _, feature_schema = _validators()
    for building in buildings:
        feature_schema.validate(building.feature)
        attributes = building.feature["CityObjects"][building.id]["attributes"]
        assert attributes["bgt_type"] == "pand"
        if attributes.get("o3d_building_cut_by_tile_edge") and building.status not in ("failed", "not closed"):
            assert building.status == "doubtful" and "cut_by_tile_edge" in attributes["o3d_building_flags"]
    cut = [b for b in buildings if b.feature["CityObjects"][b.id]["attributes"].get("o3d_building_cut_by_tile_edge")]
    assert len(cut) == 13
    assert sum(b.status in ("ok", "doubtful") for b in buildings) >= 20
    # The 9 the tiles hold whole stand on their footprints unflagged: their fit is judged on the
    # model returned, and the roof details a model leaves out send none to completion.
    whole = [b for b in buildings if b not in cut]
    assert len(whole) == 9 and all(b.status == "ok" for b in whole), [(b.id, b.status) for b in whole]
    # Every footprint with building points has an LoD 2.2 solid: its model, or its block where
    # no model could be made (one with 59 points and no plane among them, one with 23).
    modes = {b.id: b.feature["CityObjects"][b.id]["attributes"]["o3d_building_extrusion_mode"] for b in buildings}
    for building in buildings:
        lods = [g["lod"] for g in building.feature["CityObjects"][building.id]["geometry"]]
        assert ("2.2" in lods) == (modes[building.id] != "skip")
    assert "skip" not in modes.values() and list(modes.values()).count("lod12_fallback") >= 2
    # Each solid stands on a GroundSurface and no RoofSurface faces down (footprint 16's wedge,
    # its bottom rising 0.6 -> 2.6 m, once had a RoofSurface for a bottom: `label_for_normal`).
    for building in buildings:
        vertices = np.asarray(building.feature["vertices"], dtype=float)
        for geometry in building.feature["CityObjects"][building.id]["geometry"]:
            if geometry["lod"] != "2.2":
                continue
            surfaces = geometry["semantics"]["surfaces"]
            types = [surfaces[v]["type"] for v in geometry["semantics"]["values"][0]]
            assert "GroundSurface" in types, building.id
            for face, kind in zip(geometry["boundaries"][0], types):
                ring = vertices[face[0]]
                normal_z = np.cross(ring, np.roll(ring, -1, axis=0)).sum(axis=0)[2]
                assert kind != "RoofSurface" or normal_z > 0, building.id


def test_footprints_in_lon_lat_meet_a_tile_in_rd(tile_files, tmp_path):
    """The LAS header says EPSG:28992; footprints written in RFC 7946's lon/lat are reprojected
    to it and give the same buildings as the RD footprints."""
    pyproj = pytest.importorskip("pyproj", reason="the gis extra (pyproj) is not installed")
    tile, las, footprints, folder = tile_files
    to_lonlat = pyproj.Transformer.from_crs(28992, 4326, always_xy=True)
    document = json.loads(footprints.read_text())
    for feature in document["features"]:
        feature["geometry"]["coordinates"] = [[list(to_lonlat.transform(x, y)) for x, y in ring]
                                              for ring in feature["geometry"]["coordinates"]]
    lonlat = tmp_path / "lonlat.geojson"
    lonlat.write_text(json.dumps(document))
    config = TileConfig(lods=("2.2",))
    native = reconstruct_tile(las, footprints, id_field="identificatie", config=config)
    moved = reconstruct_tile(las, lonlat, id_field="identificatie", config=config)
    assert [(b.id, b.status) for b in moved] == [(b.id, b.status) for b in native]
    volume = lambda b: b.feature["CityObjects"][b.id]["attributes"].get("o3d_building_volume_m3")  # noqa: E731
    assert sum(b.status == "ok" for b in native) == 3
    for a, b in zip(native, moved):
        if a.status == "ok":
            assert volume(b) == pytest.approx(volume(a), rel=0.01)


def test_models_stand_on_their_footprints_unless_asked_not_to(tile_files, tmp_path):
    """By default each LoD 2.2 solid's plan is its footprint (neighbours then share their
    party walls); ``--model-walls`` writes the models as reconstructed."""
    import shapely

    from o3d_building.io.footprints import read_footprint_layer

    _, las, footprints, _ = tile_files
    polygons = {f.id: f.polygon for f in read_footprint_layer(footprints, id_field="identificatie")}
    out = tmp_path / "on.city.jsonl"
    buildings = reconstruct_tile(las, footprints, out, id_field="identificatie")
    header = json.loads(out.read_text().splitlines()[0])
    scale, translate = np.array(header["transform"]["scale"]), np.array(header["transform"]["translate"])
    for building in buildings[:3]:
        city_object = building.feature["CityObjects"][building.id]
        vertices = np.array(building.feature["vertices"]) * scale + translate
        solid = [g for g in city_object["geometry"] if g["lod"] == "2.2"][0]
        kinds = [s["type"] for s in solid["semantics"]["surfaces"]]
        ground = [shapely.Polygon(vertices[face[0]][:, :2]) for face, v in zip(solid["boundaries"][0], solid["semantics"]["values"][0])
                  if kinds[v] == "GroundSurface"]
        footprint = polygons[building.id]
        assert shapely.union_all(ground).symmetric_difference(footprint).area < 1e-3 * footprint.length
    off = tmp_path / "off.city.jsonl"
    main(["tile", str(las), "--footprints", str(footprints), "-o", str(off), "--id-field", "identificatie", "--model-walls"])
    as_reconstructed = reconstruct_tile(las, footprints, id_field="identificatie", config=TileConfig(walls_on_footprint=False))
    lines = [json.loads(line) for line in off.read_text().splitlines()[1:]]
    assert [f["CityObjects"][f["id"]]["geometry"] for f in lines] == \
        [b.feature["CityObjects"][b.id]["geometry"] for b in as_reconstructed]
    assert [b.feature["CityObjects"][b.id]["geometry"] for b in as_reconstructed[:3]] != \
        [b.feature["CityObjects"][b.id]["geometry"] for b in buildings[:3]]
