"""A tile's points gathered by footprint, a chunk at a time."""

import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.city import gather
from o3d_building.city.gather import FootprintPoints, open_tiles, points_by_footprint


@pytest.fixture(scope="module")
def tile_files(tmp_path_factory):
    pytest.importorskip("laspy", reason="the las extra (laspy, lazrs) is not installed")
    folder = tmp_path_factory.mktemp("gather")
    tile = synthetic.make_tile(("gable", "hip", "flat", "shed"), seed=0)
    return tile, tile.write_las(folder / "tile.laz", epsg=28992), None, folder


def test_points_by_footprint_matches_a_plain_test():
    import shapely

    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 200, size=(50000, 2))
    squares = [shapely.box(x, y, x + 15, y + 10) for x, y in rng.uniform(0, 180, size=(20, 2))]
    fast = points_by_footprint(xy, squares, buffer=0.5)
    for square, got in zip(squares, fast):
        want = np.flatnonzero(shapely.contains_xy(square.buffer(0.5), xy[:, 0], xy[:, 1]))
        assert np.array_equal(got, want)


def test_a_las_tile_read_in_chunks_keeps_exactly_the_classes_asked_for(tile_files, monkeypatch):
    import laspy

    from o3d_building.city import gather

    _, las, _, _ = tile_files
    whole = laspy.read(str(las))
    classes = np.asarray(whole.classification)
    xyz = np.column_stack([whole.x, whole.y, whole.z])
    monkeypatch.setattr(gather, "_LAS_CHUNK", 997)  # many chunks, the last one partial
    chunks = list(gather.tile_chunks(las, (6,), (2,)))
    np.testing.assert_array_equal(np.concatenate([b for b, _ in chunks]), xyz[classes == 6])
    np.testing.assert_array_equal(np.concatenate([g for _, g in chunks]), xyz[classes == 2])
    assert len(chunks) > 5 and gather.open_tiles(las).epsg == gather._las_epsg(whole.header)
    everything = np.concatenate([b for b, _ in gather.tile_chunks(las, None, (2,))])
    np.testing.assert_array_equal(everything, xyz)


def test_gathered_chunk_by_chunk_each_footprint_gets_what_the_whole_tile_gives(tile_files, monkeypatch):
    """Read in many chunks and written one file a footprint, each footprint's points (same order)
    and ground height are those of the whole tile cut at once."""
    import laspy
    import shapely

    tile, las, _, _ = tile_files
    whole = laspy.read(str(las))
    classes = np.asarray(whole.classification)
    xyz = np.column_stack([whole.x, whole.y, whole.z])
    building, ground = xyz[classes == 6], xyz[classes == 2]
    polygons = list(tile.footprints)
    polygons.append(shapely.box(*building[:, :2].max(axis=0) + 50, *building[:, :2].max(axis=0) + 60))  # over nothing
    monkeypatch.setattr(gather, "_LAS_CHUNK", 997)
    want_points = points_by_footprint(building[:, :2], polygons, 0.5)
    want_rings = points_by_footprint(ground[:, :2], polygons, 5.0)
    wanted = np.ones(len(polygons), dtype=bool)
    wanted[1] = False
    with FootprintPoints(polygons, 0.5, 5.0, wanted=wanted) as gathered:
        gathered.gather(open_tiles(las), (6,), (2,))
        np.testing.assert_array_equal(gathered.low, building.min(axis=0))
        for k in range(len(polygons)):
            if not wanted[k]:
                assert len(gathered.points(k)) == 0 and gathered.ground_z(k) is None
                continue
            np.testing.assert_array_equal(gathered.points(k), building[want_points[k]])
            if len(want_rings[k]):
                assert gathered.ground_z(k) == np.median(ground[want_rings[k], 2])
            else:
                assert gathered.ground_z(k) is None
        assert len(gathered.points(len(polygons) - 1)) == 0
        folder = gathered._folder.name
    import os

    assert not os.path.exists(folder)  # the spill goes with the context
