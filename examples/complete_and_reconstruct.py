"""An incomplete scan made whole: crop a house, reconstruct it with and without the completion.

A quarter of a synthetic house's points nearest one viewpoint are removed (PF-Net's
crop, as an occluded corner). The scan is reconstructed as it is (``complete=False``) and with
the default ``complete="auto"``, which runs the bundled completion network when the scan's own
model shows a hole and keeps the completed model only when it is better supported. Both are
measured against the truth's volume and drawn with the points they were made from (the
completion's predictions included). For the default L-shaped house (seed 4) the crop costs the
plain model a wing (-42% of the volume, 10 faces of 12); completed, it has the truth's 12 faces
within 1% of its volume. Not every crop is rescued: benchmarks/results/incomplete.md has the
rates.

    python examples/complete_and_reconstruct.py --out examples/out

Writes ``<out>/cropped_before.png``, ``<out>/cropped_after.png`` and ``<out>/cropped_after.obj``.
"""

import argparse
from pathlib import Path

import numpy as np

import o3d_building as ob
from o3d_building import synthetic


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="examples/out", help="folder for the outputs")
    parser.add_argument("--kind", default="L", choices=synthetic.KINDS)
    parser.add_argument("--seed", type=int, default=4)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    truth = synthetic.make_building(args.kind, seed=args.seed, offset=(85000.0, 446000.0, 0.0))
    scan = synthetic.sample_surface(truth, 15000, seed=args.seed, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=args.seed)
    cloud = kept.to_open3d()
    for label, complete in (("before", False), ("after", "auto")):
        result = ob.reconstruct(cloud, ob.ReconstructionConfig(complete=complete), return_result=True)
        error = result.volume / truth.volume - 1.0 if result.watertight else float("nan")
        print(f"{label} completion: {result.summary()}; volume error {error:+.1%}, truth {truth.n_polygons} faces")
        points = np.concatenate([kept.points, result.predictions]) if len(result.predictions) else kept.points
        ob.render(result, out / f"cropped_{label}.png", points=points,
                  title=f"{label} completion: {len(result.polygons)} faces, volume {error:+.1%}")
        if complete == "auto":
            print(f"  completion: {result.completion or 'not run'}")
            ob.write_mesh(result.mesh, out / "cropped_after.obj")
    print(f"wrote {out}/cropped_before.png, cropped_after.png and cropped_after.obj")


if __name__ == "__main__":
    main()
