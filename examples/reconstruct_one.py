"""Reconstruct one building the way an Open3D user works: read, reconstruct, write, look.

    python examples/reconstruct_one.py                         # the bundled gable sample
    python examples/reconstruct_one.py my_scan.ply --out out/  # any cloud Open3D or laspy reads

Writes ``<out>/<name>.obj``, ``<out>/<name>.city.json`` and ``<out>/<name>.png``.
"""

import argparse
from pathlib import Path

import open3d as o3d

import o3d_building as ob


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cloud", nargs="?", default=str(ob.samples.path("gable")), help="point cloud file")
    parser.add_argument("--out", default="examples/out", help="folder for the outputs")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = Path(args.cloud).name.split(".")[0]

    cloud = ob.read_point_cloud(args.cloud)  # an o3d.geometry.PointCloud; normals are estimated inside
    result = ob.reconstruct(cloud, return_result=True)
    print(result.summary())
    mesh: o3d.geometry.TriangleMesh = result.mesh
    print(f"closed and manifold: {mesh.is_edge_manifold(allow_boundary_edges=False) and mesh.is_vertex_manifold()}")
    o3d.io.write_triangle_mesh(str(out / f"{name}.obj"), mesh)
    ob.write_cityjson(result, out / f"{name}.city.json", object_id=name)
    ob.render(result, out / f"{name}.png", points=cloud, title=f"{name}: {len(result.polygons)} faces")
    print(f"wrote {out / name}.obj, .city.json and .png")


if __name__ == "__main__":
    main()
