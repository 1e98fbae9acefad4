"""Training data: synthetic buildings and real airborne roofs, cropped, with the runtime's own input functions.

Each sample: a complete building cloud (every kind, random size and rotation) normalised to the
unit sphere; an incomplete input made by PF-Net's viewpoint crop or by the occlusion crop (a
wall or a roof face), missing share drawn around 25%; the network inputs from
`o3d_building.complete.network_inputs`; the missing region (fine and coarse truth by farthest
point sampling) with the truth's normals for the geometric term. Splits use disjoint building
seeds, and a generated split is cached as ``.npz``.

A config with ``real_roofs > 0`` draws that share of its samples from the real airborne roofs in
``../shared/data`` (`real_roof_files`): the tuning halves of City3D, Building3D and RoofN3D for
training and validation, the held-out halves for the test split; each sample is one building
turned, mirrored and stretched at random, thinned to ``n_points`` and cropped from a viewpoint.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from o3d_building import synthetic
from o3d_building.completion.network import farthest_point_sample, network_inputs, normalise

from .config import TrainConfig

CACHE = Path(__file__).resolve().parent / "cache"
#: The real data sets (read, never copied); ``O3D_BUILDING_SHARED`` overrides.
SHARED = Path(os.environ.get("O3D_BUILDING_SHARED", Path(__file__).resolve().parents[2] / "shared" / "data"))
#: Every this-many-th building of the tuning halves is kept for validation, the rest trains.
VAL_EVERY = 6


def make_sample(config: TrainConfig, building_seed: int, fraction: float | None = None, noise: float = 0.0, mode: str | None = None,
                dense: bool = False):
    """One training sample as a dict of float32 arrays.

    ``dense=True`` adds ``"partial_dense"`` (every kept input point, (K, 3), K varies) and
    ``"complete_dense"`` (a fresh 16384-point sample of the whole surface), both in the
    sample's unit-sphere frame, for whole-shape metrics; such samples don't stack.
    """
    rng = np.random.default_rng(building_seed)
    if config.real_roofs > 0 and rng.random() < config.real_roofs:
        return _make_real_sample(config, building_seed, rng, dense)
    kind = synthetic.KINDS[building_seed % len(synthetic.KINDS)]
    building = synthetic.make_building(kind, seed=building_seed)
    scan = synthetic.sample_surface(building, config.n_points, seed=building_seed, include_ground=False)
    if config.patterns:
        if _left_whole(config, rng):
            kept = synthetic.thin_walls(scan, building, seed=building_seed)
            removed = kept.subset(synthetic.point_labels(kept, building) == "roof")
        else:
            kept, removed = _crop_by_pattern(config, scan, building, rng, building_seed, mode)
        frame_points = kept.points if config.frame == "partial" else scan.points
        _, centre, scale = normalise(frame_points)
        points = (scan.points - centre) / scale
        kept = synthetic.Scan((kept.points - centre) / scale, kept.normals, kept.polygon_ids)
        removed = synthetic.Scan((removed.points - centre) / scale, removed.normals, removed.polygon_ids)
    else:
        points, centre, scale = normalise(scan.points)
        kept, removed = _crop_classic(config, synthetic.Scan(points, scan.normals, scan.polygon_ids), building, rng, building_seed,
                                      fraction, mode)
    dense_truth = None
    if dense:
        dense_truth = (synthetic.sample_surface(building, 16384, seed=building_seed + 1, include_ground=False).points - centre) / scale
    partial = kept.points
    if noise > 0:
        partial = partial + rng.normal(0.0, noise, partial.shape)
    return _network_sample(config, points, partial, removed, building_seed, dense_truth)


def _network_sample(config: TrainConfig, points, partial, removed, seed: int, dense_truth=None) -> dict:
    """The arrays of one sample from normalised (complete, kept, removed) clouds."""
    high, low = network_inputs(partial, config.n_high, config.n_low, seed=seed)
    lowest = low[farthest_point_sample(low[:, :3], max(config.n_low // 2, 8), seed=seed)]
    fine_idx = farthest_point_sample(removed.points, config.n_fine, seed=seed)
    fine = removed.points[fine_idx]
    coarse = fine[farthest_point_sample(fine, config.n_coarse, seed=seed)]
    extra = {"partial_dense": partial.astype(np.float32), "complete_dense": dense_truth.astype(np.float32)} if dense_truth is not None else {}
    return {
        **extra,
        "high": high, "low": low, "lowest": lowest.astype(np.float32),
        "fine": fine.astype(np.float32), "coarse": coarse.astype(np.float32),
        "fine_normals": removed.normals[fine_idx].astype(np.float32),
        "complete": points[farthest_point_sample(points, config.n_high, seed=seed)].astype(np.float32),
    }


def real_roof_files(split: str) -> list[Path]:
    """The real airborne roofs a split draws from (sorted file order within each set).

    ``"train"`` and ``"val"``: the first half of each of City3D, Building3D and RoofN3D (the
    halves the project tunes on), every `VAL_EVERY`-th of them kept for ``"val"``; ``"test"``:
    the second halves, which the reconstruction benchmarks report as held out.

    Raises
    ------
    FileNotFoundError
        ``../shared/data`` (or ``O3D_BUILDING_SHARED``) holds none of the sets.
    """
    sets = [sorted((SHARED / "city3d").glob("*.ply")), sorted((SHARED / "building3d" / "xyz").glob("*.xyz")),
            sorted((SHARED / "roofn3d").rglob("*.pts"))]
    if not any(sets):
        raise FileNotFoundError(f"no real roofs under {SHARED} (set O3D_BUILDING_SHARED): a real_roofs config needs them")
    chosen = []
    for files in sets:
        first, second = files[:len(files) // 2], files[len(files) // 2:]
        if split == "test":
            chosen += second
        else:
            chosen += [f for i, f in enumerate(first) if (i % VAL_EVERY == VAL_EVERY - 1) == (split == "val")]
    return chosen


_ROOFS: dict = {}  # path -> (points recentred on their centroid, unit normals), per process


def _real_roof(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A real roof's points (metres, around their centroid) and normals (Open3D, turned up)."""
    if path not in _ROOFS:
        import open3d as o3d

        from o3d_building.io.clouds import read_point_cloud

        points = np.asarray(read_point_cloud(str(path)).points)
        points = points - points.mean(axis=0)
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
        normals = np.asarray(cloud.normals)
        # Airborne points see the roof from above: a normal's sign is that of its up component.
        normals = normals * np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
        _ROOFS[path] = (points, normals)
    return _ROOFS[path]


@lru_cache(maxsize=None)
def _usable_roofs(split: str, min_points: int) -> tuple[Path, ...]:
    """`real_roof_files` of a split with at least ``min_points`` points, listed once a process
    (every sample of a split draws from the same list). A roof with fewer points than the
    network's input (City3D 0: 72) would be all repeats."""
    return tuple(f for f in real_roof_files(split) if len(_real_roof(f)[0]) >= min_points)


def _split_of(config: TrainConfig, building_seed: int) -> str:
    for split in ("train", "val", "test"):
        if building_seed in split_seeds(config, split):
            return split
    return "train"


def _make_real_sample(config: TrainConfig, building_seed: int, rng, dense: bool) -> dict:
    """A sample from a real airborne roof of the seed's split, turned about the vertical,
    mirrored, stretched 0.85-1.15 in plan, thinned to ``n_points`` and cropped by
    ``real_fraction`` from a viewpoint above the roof (any azimuth, or the top)."""
    files = _usable_roofs(_split_of(config, building_seed), config.n_high)
    points, normals = _real_roof(files[int(rng.integers(len(files)))])
    angle = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    stretch = np.diag([rng.uniform(0.85, 1.15) * (-1.0 if rng.random() < 0.5 else 1.0), rng.uniform(0.85, 1.15), 1.0])
    warp = turn @ stretch
    take = rng.choice(len(points), config.n_points, replace=len(points) < config.n_points)
    points = points[take] @ warp.T
    # Normals of a stretched surface: the inverse transpose of the map.
    normals = normals[take] @ np.linalg.inv(warp)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    scan = synthetic.Scan(points, normals, np.zeros(len(points), dtype=np.int64))
    # PF-Net's viewpoints (radius units): the four upper diagonal corners (1, 0, 1) and the top;
    # here the corner's azimuth and height vary, and one crop in five is from the top.
    azimuth, height = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.3, 1.5)
    view = np.array([[0.0, 0.0, 1.0]]) if rng.random() < 0.2 else np.array([[np.cos(azimuth), np.sin(azimuth), height]])
    if _left_whole(config, rng):
        kept = removed = scan
    else:
        kept, removed = synthetic.crop_viewpoint(scan, float(rng.uniform(*config.real_fraction)), viewpoints=view)
    frame_points = kept.points if config.frame == "partial" else scan.points
    _, centre, scale = normalise(frame_points)
    kept = synthetic.Scan((kept.points - centre) / scale, kept.normals, kept.polygon_ids)
    removed = synthetic.Scan((removed.points - centre) / scale, removed.normals, removed.polygon_ids)
    # A real roof has no denser truth than its own points.
    return _network_sample(config, (scan.points - centre) / scale, kept.points, removed, building_seed,
                           dense_truth=(scan.points - centre) / scale if dense else None)


def _left_whole(config: TrainConfig, rng) -> bool:
    """Whether a sample stays whole (`TrainConfig.whole_share`); draws nothing when the share is 0,
    so that the other configs' samples are those they always were."""
    return config.whole_share > 0 and rng.random() < config.whole_share


def _crop_classic(config: TrainConfig, scan, building, rng, building_seed: int, fraction, mode):
    """The recorded configs' crop: a viewpoint crop around 25%, or an occlusion of one face."""
    fraction = fraction if fraction is not None else float(rng.uniform(*config.crop_fraction))
    mode = mode or ("occlusion" if rng.random() < config.occlusion_share else "viewpoint")
    kept = removed = None
    if mode == "occlusion":
        target = "wall" if rng.random() < 0.6 else "roof"
        kept, removed = synthetic.crop_occlusion(scan, building, target, seed=building_seed)
        if not 0.08 <= len(removed) / len(scan) <= 0.45:
            kept = None
    if kept is None:
        kept, removed = synthetic.crop_viewpoint(scan, fraction, seed=building_seed)
    return kept, removed


def _crop_by_pattern(config: TrainConfig, scan, building, rng, building_seed: int, pattern: str | None = None):
    """A crop of ``config.patterns``, drawn by share (or ``pattern``). A crop that leaves under
    3% or over 60% of the points missing, or fewer than 64 kept, becomes a viewpoint crop."""
    names = [name for name, _ in config.patterns]
    shares = np.array([share for _, share in config.patterns], dtype=float)
    pattern = pattern or names[int(rng.choice(len(names), p=shares / shares.sum()))]
    widths = {"viewpoint": config.pattern_fraction, "band": config.band_width, "airborne_part": config.airborne_fraction}
    fraction = float(rng.uniform(*widths.get(pattern, config.pattern_fraction)))
    try:
        kept, removed = synthetic.crop_pattern(scan, building, pattern, seed=building_seed, fraction=fraction)
    except ValueError:
        kept = None
    if kept is None or not (0.03 <= len(removed) / len(scan) <= 0.6) or len(kept) < 64:
        kept, removed = synthetic.crop_viewpoint(scan, fraction, seed=building_seed)
    return kept, removed


def _pattern_key(config: TrainConfig) -> str:
    """A stable cache-key part for a patterns config ('' for the recorded configs)."""
    if not config.patterns:
        return ""
    import hashlib

    text = repr((config.patterns, config.pattern_fraction, config.band_width, config.airborne_fraction, config.frame)
                + ((config.real_roofs, config.real_fraction, VAL_EVERY) if config.real_roofs else ())
                + ((config.whole_share,) if config.whole_share else ()))
    return "_" + hashlib.sha256(text.encode()).hexdigest()[:8]


def split_seeds(config: TrainConfig, split: str) -> range:
    start, count = {
        "train": (config.train_seed, config.n_train),
        "val": (config.val_seed, config.n_val),
        "test": (config.test_seed, config.n_test),
    }[split]
    return range(start, start + count)


def load_split(config: TrainConfig, split: str, cache: bool = True, workers: int | None = None) -> dict:
    """All samples of a split stacked (N, ...), from the cache when it matches the config.

    A split not cached yet is generated in ``workers`` processes (default: every core); each
    sample depends only on its building seed, so the arrays are the same for any count.
    """
    key = f"{config.name}{_pattern_key(config)}_{split}_{config.n_points}_{config.n_high}_{config.n_low}_{config.n_coarse}_{config.n_fine}_{len(split_seeds(config, split))}"
    path = CACHE / f"{key}.npz"
    if cache and path.exists():
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    seeds = split_seeds(config, split)
    workers = workers or os.cpu_count() or 1
    if workers > 1 and len(seeds) > workers:
        with ProcessPoolExecutor(workers) as pool:
            samples = list(pool.map(partial(make_sample, config), seeds, chunksize=max(1, len(seeds) // (4 * workers))))
    else:
        samples = [make_sample(config, s) for s in seeds]
    stacked = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
    if cache:
        CACHE.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **stacked)
    return stacked
