"""Fuzz: whatever the scan, reconstruct returns a model or raises one of our typed errors.

Hypothesis draws synthetic scans with random crops, dropped walls, noise, outliers, duplicated
points, scales from millimetres to kilometres, any rotation (Y-up included), two buildings in
one cloud, and clouds of 0-50 points. An exception that is not a `BuildingError` fails, and so
does a case past the hang guard (``_HANG_SECONDS``, far above a normal case's second or two).
"""

import time
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="the test extra (hypothesis) is not installed")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building import synthetic  # noqa: E402

_HANG_SECONDS = 120.0


@st.composite
def scans(draw):
    kind = draw(st.sampled_from(synthetic.KINDS))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    building = synthetic.make_building(kind, seed=seed)
    tiny = draw(st.booleans()) and draw(st.booleans())  # a quarter of the cases: 0-50 points
    n = draw(st.integers(0, 50)) if tiny else draw(st.integers(300, 4000))
    if n == 0:
        return np.zeros((0, 3))
    scan = synthetic.sample_surface(building, n, seed=seed, noise=draw(st.sampled_from([0.0, 0.02, 0.2])),
                                    outliers=draw(st.sampled_from([0.0, 0.05, 0.3])), include_ground=draw(st.booleans()))
    pattern = draw(st.sampled_from(("none",) + synthetic.PATTERNS))
    if pattern != "none" and len(scan) > 20:
        try:
            scan, _ = synthetic.crop_pattern(scan, building, pattern, seed=seed, fraction=draw(st.floats(0.1, 0.5)))
        except ValueError:
            pass
    points = scan.points
    if draw(st.booleans()):  # duplicated points
        points = np.concatenate([points, points[rng.choice(len(points), max(len(points) // 3, 1))]]) if len(points) else points
    if draw(st.booleans()) and len(points):  # a second building beside the first
        other = synthetic.sample_surface(synthetic.make_building(draw(st.sampled_from(synthetic.KINDS)), seed=seed + 1),
                                         max(len(points) // 2, 1), seed=seed + 1).points
        points = np.concatenate([points, other + [60.0, 0.0, 0.0]])
    if draw(st.booleans()):
        points = points @ synthetic.rotation_matrix(draw(st.tuples(*[st.floats(-np.pi, np.pi)] * 3))).T
    elif draw(st.booleans()):
        points = points @ synthetic_y_up()
    scale = draw(st.sampled_from([1e-3, 1.0, 1.0, 1e3]))
    return points * scale + draw(st.sampled_from([0.0, 5e5]))


def synthetic_y_up() -> np.ndarray:
    from o3d_building.geometry.frame import UP_AXES

    return UP_AXES["y"]


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scans())
def test_reconstruct_returns_a_model_or_a_typed_error(points):
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ob.DoubtfulModelWarning)
        try:
            result = ob.reconstruct(points, ob.ReconstructionConfig(select=ob.SelectConfig(time_limit=5.0)), return_result=True)
        except ob.BuildingError:
            result = None
    assert time.perf_counter() - start < _HANG_SECONDS
    if result is not None and result.watertight:
        assert np.isfinite(np.asarray(result.mesh.vertices)).all()
