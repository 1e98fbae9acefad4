"""io.footprints: footprints read from files or given as rings, and the points over one."""

import json

import numpy as np
import pytest

from o3d_building.errors import FootprintError
from o3d_building.io.footprints import footprint_polygon, read_footprints


def test_footprint_ring_is_moved_to_the_local_frame():
    ring = np.array([[500000.0, 6500000.0], [500010, 6500000], [500010, 6500005], [500000, 6500005]])
    polygon = footprint_polygon(ring, np.array([500005.0, 6500002.5, 0.0]))
    assert abs(polygon.area - 50.0) < 1e-6
    assert np.allclose(polygon.centroid.coords[0], (0.0, 0.0))


def test_an_obj_footprint_takes_its_faces_ring_order(tmp_path):

    # City3D writes the ring as a face ("f 3//3 1//1 ..."), its vertices in another order.
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10.0]])
    order = [2, 0, 3, 1]  # vertex lines in a scrambled order
    text = "".join(f"v {square[i, 0]} {square[i, 1]} 0\n" for i in order)
    ring = [order.index(k) + 1 for k in range(4)]
    text += "f " + " ".join(f"{i}//{i}" for i in ring) + "\n"
    path = tmp_path / "fp.obj"
    path.write_text(text)
    polygon = footprint_polygon(path, np.zeros(3))
    assert polygon.area == pytest.approx(100.0)
    # Without the face, the scrambled vertex order is a bow tie: a typed error that says why.
    (tmp_path / "bad.obj").write_text("".join(f"v {square[i, 0]} {square[i, 1]} 0\n" for i in order))
    with pytest.raises(FootprintError, match="Self-intersection"):
        footprint_polygon(tmp_path / "bad.obj", np.zeros(3))


def test_city3d_large_block_footprint_is_read(tmp_path):
    from .conftest import shared_folder

    folder = shared_folder("city3d_large")
    polygon = footprint_polygon(folder / "001_footprint.obj", np.zeros(3))
    assert polygon.area == pytest.approx(993, abs=1.0)


def test_crop_to_footprint_keeps_the_points_over_it_and_its_overhang():
    from o3d_building.io.footprints import crop_to_footprint

    xy = np.random.default_rng(0).uniform(-20, 20, size=(20000, 2))
    points = np.column_stack([xy, np.zeros(len(xy))])
    square = np.array([[-5, -5], [5, -5], [5, 5], [-5, 5.0]])
    inside = crop_to_footprint(points, square, buffer=0.0)
    assert np.all(np.abs(inside[:, :2]) <= 5.0)
    assert len(inside) == pytest.approx(len(points) * 100 / 1600, rel=0.1)
    grown = crop_to_footprint(points, square, buffer=1.0)
    assert np.abs(grown[:, :2]).max() > 5.5 and np.all(np.abs(grown[:, :2]) <= 6.0)


def test_footprints_from_geojson_multipolygon_with_holes(tmp_path):
    ring = [[0, 0], [20, 0], [20, 20], [0, 20], [0, 0]]
    hole = [[5, 5], [5, 10], [10, 10], [10, 5], [5, 5]]
    other = [[30, 0], [40, 0], [40, 10], [30, 10], [30, 0]]
    path = tmp_path / "fp.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "a"}, "geometry": {"type": "MultiPolygon", "coordinates": [[ring, hole], [other]]}}]}))
    footprints = read_footprints(path, id_field="id")
    assert [name for name, _ in footprints] == ["a-0", "a-1"]
    assert footprints[0][1].area == pytest.approx(400 - 25)
    from o3d_building.errors import FootprintError

    with pytest.raises(FootprintError, match="no field"):
        read_footprints(path, id_field="fid")


@pytest.mark.parametrize("suffix", [".gpkg", ".shp"])
def test_footprints_from_geopackage_and_shapefile(tmp_path, suffix):
    pytest.importorskip("pyogrio", reason="the gis extra (pyogrio) is not installed")
    import shapely
    from pyogrio.raw import write

    polygons = [shapely.box(0, 0, 10, 8), shapely.box(20, 0, 32, 9).difference(shapely.box(24, 3, 27, 6))]
    path = tmp_path / f"footprints{suffix}"
    write(path, geometry=shapely.to_wkb(polygons), field_data=[np.array(["x1", "x2"])], fields=["bag_id"],
                  geometry_type="Polygon", crs="EPSG:28992")
    footprints = read_footprints(path, id_field="bag_id")
    assert [name for name, _ in footprints] == ["x1", "x2"]
    assert [p.area for _, p in footprints] == pytest.approx([80.0, 108.0 - 9.0])
    from o3d_building.io.footprints import footprint_polygon

    assert footprint_polygon(path, np.zeros(3)).area == pytest.approx(80.0)  # reconstruct(footprint=path)


def test_a_missing_or_degenerate_footprint_is_a_footprint_error(tmp_path):
    with pytest.raises(FootprintError, match="not found"):
        footprint_polygon(tmp_path / "missing.geojson", np.zeros(3))
    with pytest.raises(FootprintError, match="at least 3 points"):
        footprint_polygon(np.array([[0.0, 0.0], [1.0, 1.0]]), np.zeros(3))


def test_a_shapely_multipolygon_footprint_gives_its_largest_part_and_a_line_is_refused():
    # A two-part plan (a model's, or a cadastre's) once reached the outline stage whole and
    # failed there as an internal error.
    import shapely

    parts = shapely.MultiPolygon([shapely.box(0, 0, 10, 8), shapely.box(20, 0, 23, 3)])
    polygon = footprint_polygon(parts, np.zeros(3))
    assert polygon.geom_type == "Polygon" and polygon.area == pytest.approx(80.0)
    with pytest.raises(FootprintError, match="not a LineString"):
        footprint_polygon(shapely.LineString([(0, 0), (5, 5)]), np.zeros(3))


def test_a_two_part_footprint_reconstructs_on_its_largest_part():
    import shapely

    import o3d_building as ob
    from o3d_building import synthetic

    truth = synthetic.make_building("gable", seed=0)
    cloud = synthetic.scan_airborne(truth, 8000, seed=0, noise=0.03, wall_density=0.02).points
    lo, hi = cloud[:, :2].min(axis=0), cloud[:, :2].max(axis=0)
    parts = shapely.MultiPolygon([shapely.box(*lo, *hi), shapely.box(hi[0] + 5, lo[1], hi[0] + 7, lo[1] + 2)])
    result = ob.reconstruct(cloud, return_result=True, footprint=parts)
    assert result.watertight


def _lonlat_copy(path, out, crs_member=None):
    """The GeoJSON at ``path`` (EPSG:28992) with every coordinate turned to lon/lat."""
    pyproj = pytest.importorskip("pyproj", reason="the gis extra (pyproj) is not installed")
    to_lonlat = pyproj.Transformer.from_crs(28992, 4326, always_xy=True)
    document = json.loads(path.read_text())
    for feature in document["features"]:
        feature["geometry"]["coordinates"] = [[list(to_lonlat.transform(x, y)) for x, y in ring]
                                              for ring in feature["geometry"]["coordinates"]]
    document.pop("crs", None)
    if crs_member:
        document["crs"] = {"type": "name", "properties": {"name": crs_member}}
    out.write_text(json.dumps(document))
    return out


def _rd_boxes(tmp_path):
    rings = [[[85000.0, 446000.0], [85012.0, 446000.0], [85012.0, 446009.0], [85000.0, 446009.0], [85000.0, 446000.0]],
             [[85030.0, 446020.0], [85041.0, 446020.0], [85041.0, 446035.0], [85030.0, 446035.0], [85030.0, 446020.0]]]
    path = tmp_path / "rd.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
                                "features": [{"type": "Feature", "id": f"b{k}", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [r]}}
                                             for k, r in enumerate(rings)]}))
    return path


def test_footprints_in_lon_lat_are_reprojected_to_the_tiles_crs(tmp_path):
    from o3d_building.io.footprints import read_footprint_layer

    rd = _rd_boxes(tmp_path)
    native = read_footprint_layer(rd, crs=28992)
    for crs_member in (None, "urn:ogc:def:crs:OGC:1.3:CRS84"):
        lonlat = _lonlat_copy(rd, tmp_path / "lonlat.geojson", crs_member)
        # EPSG:7415 is RD New with NAP heights: the same plan frame.
        for target in (28992, "EPSG:7415"):
            moved = read_footprint_layer(lonlat, crs=target)
            assert [f.id for f in moved] == ["b0", "b1"]
            for a, b in zip(native, moved):
                assert b.polygon.area == pytest.approx(a.polygon.area, rel=1e-3)
                assert a.polygon.centroid.distance(b.polygon.centroid) < 0.01
    # A projected file asked for in its own CRS, or in another horizontally equal one, is left as it is.
    assert read_footprint_layer(rd, crs="EPSG:7415")[0].polygon.equals(native[0].polygon)
    with pytest.raises(FootprintError, match="cannot reproject"):
        read_footprint_layer(rd, crs=999999)


def test_footprints_in_degrees_with_no_crs_to_reproject_to_are_refused(tmp_path):
    lonlat = _lonlat_copy(_rd_boxes(tmp_path), tmp_path / "lonlat.geojson", "urn:ogc:def:crs:OGC:1.3:CRS84")
    with pytest.raises(FootprintError, match="in degrees"):
        read_footprints(lonlat)
    # With no crs member the frame is unknown: read as given (a local frame in metres looks alike).
    plain = _lonlat_copy(_rd_boxes(tmp_path), tmp_path / "plain.geojson")
    assert read_footprints(plain)[0][1].bounds[0] == pytest.approx(5.0, abs=1.0)
