"""Regenerate the bundled samples in o3d_building/samples/ (deterministic)."""

import json
from pathlib import Path

from o3d_building import synthetic
from o3d_building.io.clouds import write_point_cloud

SAMPLES = {
    # name: (kind, seed, scan, n_points, noise in metres)
    "gable": ("gable", 3, "complete", 6000, 0.01),
    "hip": ("hip", 5, "complete", 6000, 0.01),
    "L": ("L", 7, "complete", 8000, 0.01),
    "multi": ("multi", 2, "complete", 8000, 0.01),
    "airborne_gable": ("gable", 11, "airborne", 5000, 0.03),
}


def main(folder: Path) -> None:
    index = {}
    for name, (kind, seed, scan, n_points, noise) in SAMPLES.items():
        building = synthetic.make_building(kind, seed=seed)
        if scan == "complete":
            cloud = synthetic.sample_surface(building, n_points, seed=seed, noise=noise)
        else:
            cloud = synthetic.scan_airborne(building, n_points, seed=seed, noise=noise)
        file = f"{name}.ply"
        write_point_cloud(cloud.points, folder / file)
        index[name] = {"file": file, "kind": kind, "seed": seed, "scan": scan, "n_points": n_points, "noise_m": noise}
    (folder / "index.json").write_text(json.dumps(index, indent=2) + "\n")


if __name__ == "__main__":
    main(Path(__file__).resolve().parents[1] / "o3d_building" / "samples")
