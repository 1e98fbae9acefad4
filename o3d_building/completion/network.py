"""Completion: predict a building's missing points with the exported GAN generator (ONNX).

The network's inputs are built here, in numpy and Open3D, by the same functions training uses
(`training/` imports them), so training and inference see identical inputs: the cloud is
normalised to the unit sphere, two resolutions are taken by farthest point sampling, and each
point's curvature ``l0 / (l0 + l1 + l2)`` comes from its k-neighbour covariance (Open3D) and
numpy's ``eigvalsh``, min-max normalised per cloud. The model file is checked against the
sha256 in its JSON card. onnxruntime runs it; torch is never imported.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ModelFileError
from ..geometry.frame import Recentred, as_points
from ..geometry.neighbours import local_covariances

__all__ = ["curvature", "farthest_point_sample", "normalise", "network_inputs", "CompletionModel", "complete", "predict_missing", "check_draws", "lowest_resolution", "default_model_path", "bundled_model", "DEFAULT_MODEL", "AIRBORNE_MODEL"]


#: The bundled generator's file name: the cpu network trained on incomplete-scan patterns and
#: normalised as the runtime does (models/cpu_mix.json). models/cpu.onnx, the first cpu model,
#: stays beside it for the recorded completion tables.
DEFAULT_MODEL = "cpu_mix.onnx"
#: The bundled generator for airborne scans (roofs, hardly any walls): the same cpu network
#: trained on the real roofs' tuning halves of City3D, Building3D and RoofN3D, cropped, and on
#: synthetic airborne scans (models/cpu_roof.json). ``complete="auto"`` takes it for an airborne
#: scan whose outline looks cut (`completion.policy.CompletionPolicy.model_for`), ``complete=True`` for a
#: scan whose planes hold hardly any wall (`completion.policy.CompletionPolicy.model_for_planes`).
AIRBORNE_MODEL = "cpu_roof.onnx"


def default_model_path(name: str = DEFAULT_MODEL) -> Path:
    """A bundled generator (default `DEFAULT_MODEL`): ``o3d_building/models/<name>`` (installed
    package) or the repository's ``models/<name>``."""
    package = Path(__file__).resolve().parents[1]
    for candidate in (package / "models" / name, package.parent / "models" / name):
        if candidate.exists():
            return candidate
    return package / "models" / name


def bundled_model(name_or_path) -> str:
    """A completion model's path from a file path, or from a bundled model's name (``"cpu_mix"``,
    ``"cpu_roof"``, with or without ``.onnx``).

    Raises
    ------
    ModelFileError
        Neither a file nor a bundled model; the message names the bundled ones.
    """
    path = Path(name_or_path)
    if path.is_file():
        return str(path)
    name = path.name if path.suffix == ".onnx" else f"{path.name}.onnx"
    candidate = default_model_path(name)
    if str(path.parent) in ("", ".") and candidate.is_file():
        return str(candidate)
    bundled = sorted(p.stem for p in default_model_path().parent.glob("*.onnx"))
    raise ModelFileError(f"{name_or_path}: no such model file, nor a bundled model (bundled: {', '.join(bundled) or 'none'})")


def curvature(points: np.ndarray, k: int = 16) -> np.ndarray:
    """(N,) surface variation ``l0 / (l0 + l1 + l2)`` of each point's k-neighbour covariance."""
    eig = np.linalg.eigvalsh(local_covariances(points, k))
    total = eig.sum(axis=1)
    return np.where(total > 0, eig[:, 0] / np.where(total > 0, total, 1.0), 0.0)


def farthest_point_sample(points: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """Indices of ``n`` points chosen by farthest point sampling (with repeats if N < n)."""
    count = len(points)
    rng = np.random.default_rng(seed)
    if count <= n:
        extra = rng.choice(count, n - count, replace=True) if n > count else np.zeros(0, dtype=np.int64)
        return np.concatenate([np.arange(count), extra]).astype(np.int64)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = rng.integers(count)
    # One contiguous array a coordinate and preallocated buffers: the distances are computed as
    # np.linalg.norm(points - p, axis=1) computes them ((dx^2 + dy^2) + dz^2, then the root),
    # to the bit, without an (N, 3) temporary a step.
    x, y, z = (np.ascontiguousarray(points[:, k], dtype=np.float64) for k in range(3))
    nearest = np.full(count, np.inf)
    distance, buffer = np.empty(count), np.empty(count)
    for i in range(n):
        if i:
            chosen[i] = int(np.argmax(nearest))
        px, py, pz = x[chosen[i]], y[chosen[i]], z[chosen[i]]
        np.subtract(x, px, out=distance)
        np.multiply(distance, distance, out=distance)
        np.subtract(y, py, out=buffer)
        np.multiply(buffer, buffer, out=buffer)
        np.add(distance, buffer, out=distance)
        np.subtract(z, pz, out=buffer)
        np.multiply(buffer, buffer, out=buffer)
        np.add(distance, buffer, out=distance)
        np.sqrt(distance, out=distance)
        np.minimum(nearest, distance, out=nearest)
    return chosen


def normalise(points: np.ndarray):
    """Centre on the bounding box and scale into the unit sphere; returns (points, centre, scale)."""
    centre = Recentred.around(points).offset
    scale = float(np.linalg.norm(points - centre, axis=1).max()) or 1.0
    return (points - centre) / scale, centre, scale


def network_inputs(points: np.ndarray, n_high: int, n_low: int, k: int = 16, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The generator's two inputs for one normalised cloud.

    Returns
    -------
    high : (n_high, 4) float32
        x y z and min-max normalised curvature.
    low : (n_low, 4) float32
        A farthest-point subset of ``high``.
    """
    high_idx = farthest_point_sample(points, n_high, seed)
    high = points[high_idx]
    curv = curvature(high, k)
    span = curv.max() - curv.min()
    curv = (curv - curv.min()) / span if span > 0 else np.zeros_like(curv)
    features = np.column_stack([high, curv]).astype(np.float32)
    low_idx = farthest_point_sample(high, n_low, seed)
    return features, features[low_idx]


_LOADED: dict = {}  # (path, size, mtime) -> CompletionModel, see CompletionModel.load


def lowest_resolution(low: np.ndarray, seed: int = 0) -> np.ndarray:
    """The third input of a three-resolution (PF-Net-like) generator: a farthest-point half of
    ``low`` ((n, 4) -> (max(n // 2, 8), 4)), as `training.data` makes it."""
    return low[farthest_point_sample(low[:, :3], max(len(low) // 2, 8), seed)]


@dataclass
class CompletionModel:
    """An exported generator and its card.

    Attributes
    ----------
    path : Path
        The ``.onnx`` file; the card is the ``.json`` beside it.
    card : dict
        Config, data seeds, metrics, sha256.
    """

    path: Path
    card: dict
    _session: object = None

    @classmethod
    def load(cls, path=None) -> "CompletionModel":
        """Load and verify a model (default: the bundled one, `DEFAULT_MODEL`), once a process per file.

        The loaded model is cached by resolved path, size and modification time: a second call
        costs nothing, and a file replaced on disk is loaded and verified afresh.
        """
        path = Path(path) if path is not None else default_model_path()
        try:
            stat = path.resolve().stat()
            key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
        except OSError:
            key = None
        if key is not None and key in _LOADED:
            return _LOADED[key]
        model = cls._load_uncached(path)
        if key is not None:
            _LOADED[key] = model
        return model

    @classmethod
    def _load_uncached(cls, path: Path) -> "CompletionModel":
        import onnxruntime as ort

        card_path = path.with_suffix(".json")
        if not path.is_file() or not card_path.is_file():
            raise ModelFileError(f"{path}: completion model or its card {card_path.name} is missing")
        card = json.loads(card_path.read_text())
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if card.get("sha256") != digest:
            raise ModelFileError(f"{path}: sha256 {digest[:12]}... does not match its card ({str(card.get('sha256'))[:12]}...)")
        options = ort.SessionOptions()
        options.intra_op_num_threads = 2
        try:
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises its own untyped errors on a bad graph
            raise ModelFileError(f"{path}: onnxruntime cannot load this model: {error}") from None
        return cls(path, card, session)

    @property
    def n_high(self) -> int:
        return int(self.card["config"]["n_high"])

    @property
    def n_low(self) -> int:
        return int(self.card["config"]["n_low"])

    def predict_normalised(self, high: np.ndarray, low: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the generator on batched inputs (B, n, 4); returns (coarse, fine) (B, M, 3).

        A three-resolution model's third input is made here (`lowest_resolution`)."""
        feeds = {"high": high.astype(np.float32), "low": low.astype(np.float32)}
        if "lowest" in {i.name for i in self._session.get_inputs()}:
            feeds["lowest"] = np.stack([lowest_resolution(x) for x in feeds["low"]])
        coarse, fine = self._session.run(["coarse", "fine"], feeds)
        return coarse, fine


def check_draws(draws, name: str = "draws") -> None:
    """Raise ValueError unless ``draws`` (samplings of the network's input, `predict_missing`)
    is a positive integer; ``name`` is the parameter the message names."""
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 1:
        raise ValueError(f"{name} must be a positive integer, not {draws!r}")


def predict_missing(cloud, model: CompletionModel | str | Path | None = None, seed: int = 0, draws: int = 1) -> np.ndarray:
    """The generator's points for the missing region of an incomplete building cloud.

    Parameters
    ----------
    cloud : o3d.geometry.PointCloud or (N, 3) array
        Metres, any frame.
    model : CompletionModel or path, optional
        Default: the bundled generator (loaded once a process).
    seed : int
        Seeds the farthest point sampling of the network's inputs.
    draws : int
        Samplings of the network's inputs (seeds ``seed`` to ``seed + draws - 1``), run as one
        batch; their points are returned together. One sampling's points move with the seed
        (the network sees a different subset of the scan), so several say where the network
        agrees, and a completion's weight (`predicted`) spreads over them.

    Returns
    -------
    (draws * M, 3) float64
        Predicted points in the input's frame (M: the model's output size), draw by draw.
    """
    check_draws(draws)
    points = as_points(cloud)
    if not isinstance(model, CompletionModel):
        model = CompletionModel.load(model)
    highs, lows, frames = [], [], []
    for draw_seed in range(seed, seed + int(draws)):
        # The cloud is reduced to the network's input size first: farthest point sampling and
        # the curvature on all of a dense scan would cost seconds and change nothing the
        # network sees.
        sample = points
        if len(points) > 8 * model.n_high:
            sample = points[np.random.default_rng(draw_seed).choice(len(points), 8 * model.n_high, replace=False)]
        normalised, centre, scale = normalise(sample)
        high, low = network_inputs(normalised, model.n_high, model.n_low, seed=draw_seed)
        highs.append(high)
        lows.append(low)
        frames.append((centre, scale))
    _, fine = model.predict_normalised(np.stack(highs), np.stack(lows))
    return np.concatenate([f.astype(np.float64) * scale + centre for f, (centre, scale) in zip(fine, frames)])


def complete(cloud, model: CompletionModel | str | Path | None = None, seed: int = 0):
    """Add the predicted missing points to an incomplete building cloud.

    Parameters
    ----------
    cloud : o3d.geometry.PointCloud or (N, 3) array
        Metres, any frame.
    model : CompletionModel or path, optional
        Default: the bundled generator (`DEFAULT_MODEL`).

    Returns
    -------
    o3d.geometry.PointCloud
        The input points followed by the predicted missing region, in the input's frame.
    """
    import open3d as o3d

    points = as_points(cloud)
    predicted = predict_missing(points, model, seed=seed)
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate([points, predicted])))
