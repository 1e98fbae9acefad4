"""Pictures of models, headless."""

import numpy as np
import pytest

import o3d_building as ob
from o3d_building.render import GROUND_COLOUR, ROOF_COLOUR, WALL_COLOUR, _labelled_triangles

pytest.importorskip("matplotlib", reason="the render extra (matplotlib) is not installed")


@pytest.fixture(scope="module")
def gable():
    cloud = ob.samples.load("gable")
    return cloud, ob.reconstruct(cloud, return_result=True)


def _image(path):
    import matplotlib.image

    return matplotlib.image.imread(str(path))[..., :3]


def _share_near(image, colour, tolerance=0.12):
    # Shading scales a face's colour by 0.55-1: a pixel of that face lies on the ray to it.
    rgb = image.reshape(-1, 3)
    target = np.asarray(colour)
    scale = (rgb @ target) / (target @ target)
    on_ray = (scale > 0.5) & (scale < 1.05)  # white, the background, lies on the ray of any grey beyond 1
    return float(np.mean(on_ray & (np.linalg.norm(rgb - scale[:, None] * target, axis=1) < tolerance)))


def test_result_drawn_with_roof_and_wall_colours_and_points(gable, tmp_path):
    cloud, result = gable
    path = ob.render(result, tmp_path / "view.png", points=cloud, backend="matplotlib", size=(400, 300))
    image = _image(path)
    assert image.shape[:2] == (300, 400)
    assert _share_near(image, ROOF_COLOUR) > 0.02 and _share_near(image, WALL_COLOUR) > 0.02
    bare = _image(ob.render(result, tmp_path / "bare.png", backend="matplotlib", size=(400, 300)))
    assert not np.allclose(bare, image)  # the points are drawn over the faces


def test_files_are_labelled_by_semantics_or_normals(gable, tmp_path):
    _, result = gable
    ob.write_cityjson(result, tmp_path / "g.city.json")
    ob.write_mesh(result.mesh, tmp_path / "g.obj")
    for model in (result, tmp_path / "g.city.json", tmp_path / "g.obj"):
        vertices, triangles, labels = _labelled_triangles(model)
        assert set(labels) == {"roof", "wall", "ground"}
        # The labelled areas agree with the result's polygons, whichever way they were read.
        area = 0.5 * np.linalg.norm(np.cross(vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
                                             vertices[triangles[:, 2]] - vertices[triangles[:, 0]]), axis=1)
        roof = area[labels == "roof"].sum()
        from o3d_building.geometry.polygons import triangulate_polygon

        want = sum(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
                   for p in result.polygons if p.label == "roof" for v, t in [triangulate_polygon(p.outer, p.holes, p.normal)])
        assert roof == pytest.approx(want, rel=1e-3)
    ob.render(tmp_path / "g.city.json", tmp_path / "cj.png", backend="matplotlib")
    assert (tmp_path / "cj.png").stat().st_size > 1000


def test_render_command(gable, tmp_path):
    from o3d_building.cli import main

    _, result = gable
    ob.write_mesh(result.mesh, tmp_path / "g.ply")
    assert main(["render", str(tmp_path / "g.ply"), "--points", str(ob.samples.path("gable")), "-o", str(tmp_path / "v.png"),
                 "--backend", "matplotlib"]) == 0
    assert _share_near(_image(tmp_path / "v.png"), GROUND_COLOUR) < 0.5


def test_auto_backend_falls_back_headless(gable, tmp_path):
    _, result = gable
    path = ob.render(result, tmp_path / "auto.png")  # Open3D where it runs, else matplotlib: a picture either way
    assert path.stat().st_size > 1000


def test_bad_backend_is_refused(gable, tmp_path):
    with pytest.raises(ValueError, match="backend"):
        ob.render(gable[1], tmp_path / "x.png", backend="vtk")


def test_a_cityjsonseq_a_folder_and_a_list_draw_every_building(tmp_path):
    """A tile's `.city.jsonl` (a header, then a feature a line with its own vertices) draws all of
    its buildings, as does the folder holding it and a list of the models."""
    import json

    from o3d_building.city.batch import SEQUENCE_NAME

    paths = []
    for name in ("gable", "L"):
        path = tmp_path / f"{name}.ply"
        ob.write_point_cloud(ob.samples.load(name), path)
        paths.append(path)
    out = tmp_path / "models"
    items = ob.reconstruct_files(paths, out, fmt=".city.jsonl", time_limit=None)
    assert all(item.ok for item in items)
    sequence = out / SEQUENCE_NAME
    lines = sequence.read_text().splitlines()
    assert len(lines) == 3 and "transform" in json.loads(lines[0])
    vertices, triangles, labels = _labelled_triangles(sequence)
    alone = [_labelled_triangles(ob.reconstruct(ob.samples.load(n), return_result=True)) for n in ("gable", "L")]
    assert len(triangles) == sum(len(t) for _, t, _ in alone) and set(labels) >= {"roof", "wall"}
    assert len(_labelled_triangles(out)[1]) == len(triangles)  # the folder: its one CityJSONSeq
    both = _labelled_triangles([ob.reconstruct(ob.samples.load(n), return_result=True) for n in ("gable", "L")])
    assert len(both[1]) == len(triangles) and both[1].max() == len(both[0]) - 1
    image = _image(ob.render(sequence, tmp_path / "tile.png", backend="matplotlib", size=(300, 200)))
    assert _share_near(image, ROOF_COLOUR) > 0.01


def test_a_folder_without_cityjson_is_refused_with_its_name(tmp_path):
    with pytest.raises(ob.BuildingError, match="no .city.json"):
        _labelled_triangles(tmp_path)


def test_a_tile_building_is_drawn_once_at_its_finest_lod(tmp_path):
    """A tile's Building holds its LoD 2.2 model and its LoD 1.2 and 1.3 blocks: the model is
    drawn, not the three on top of each other; with the blocks alone, the stepped one."""
    from o3d_building import synthetic
    from o3d_building.city.tile import TileConfig, reconstruct_tile

    tile = synthetic.make_tile(seed=0)
    points = tile.points[tile.classes == 6]
    footprints = [(f"b{k}", polygon) for k, polygon in enumerate(tile.footprints)]
    every = reconstruct_tile(points, footprints, tmp_path / "all.city.jsonl")
    assert all(b.status in ("ok", "doubtful") for b in every)  # no ground points here: a flag on the ground
    model_only = reconstruct_tile(points, footprints, tmp_path / "model.city.jsonl", config=TileConfig(lods=("2.2",)))
    assert len(_labelled_triangles(tmp_path / "all.city.jsonl")[1]) == len(_labelled_triangles(tmp_path / "model.city.jsonl")[1])
    reconstruct_tile(points, footprints, tmp_path / "blocks.city.jsonl", config=TileConfig(lods=("1.2", "1.3")))
    stepped = reconstruct_tile(points, footprints, tmp_path / "stepped.city.jsonl", config=TileConfig(lods=("1.3",)))
    _, triangles, labels = _labelled_triangles(tmp_path / "blocks.city.jsonl")
    assert len(triangles) == len(_labelled_triangles(tmp_path / "stepped.city.jsonl")[1]) and set(labels) >= {"roof", "wall"}
    assert len(model_only) == len(stepped) == len(every)
