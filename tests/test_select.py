import time

import numpy as np

from o3d_building.candidates import CandidateConfig, generate_candidates
from o3d_building.energy import EnergyConfig, FaceEnergy
from o3d_building.select import SelectConfig, build_problem, select_faces


def _cube_candidates():
    normals = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1.0]])
    offsets = np.array([0.0, -4.0, 0.0, -3.0, 0.0, -2.0])
    corners = np.array([[x, y, z] for x in (0, 4) for y in (0, 3) for z in (0, 2)], dtype=float)
    support = [corners[np.isclose(corners @ n + d, 0)] for n, d in zip(normals, offsets)]
    box = np.stack([corners.min(axis=0), corners.max(axis=0)])
    return generate_candidates(normals, offsets, support, box, CandidateConfig(margin=0.5))


def test_box_is_selected_when_its_faces_are_supported():
    candidates = _cube_candidates()
    n = len(candidates.faces)
    lo, hi = np.array([0, 0, 0.0]), np.array([4, 3, 2.0])
    centres = np.array([candidates.vertices[f.corners].mean(axis=0) for f in candidates.faces])
    inside = np.all((centres >= lo - 1e-9) & (centres <= hi + 1e-9), axis=1)
    area = np.array([f.area for f in candidates.faces])
    energy = FaceEnergy(
        support=np.where(inside, 100.0, 0.0), covered=np.where(inside, area, 0.0), area=area,
        geometry=np.zeros(n), n_points=600, box_area=100.0,
    )
    selected, report = select_faces(candidates, energy)
    assert report.status == "optimal"
    assert selected.sum() == 6 and np.array_equal(selected, inside)


def test_every_segment_constraint_is_zero_or_two():
    candidates = _cube_candidates()
    n = len(candidates.faces)
    energy = FaceEnergy(np.ones(n), np.zeros(n), np.ones(n), np.zeros(n), n, 10.0)
    c, integrality, lower, upper, matrix, lo, hi, n_faces = build_problem(candidates, energy, EnergyConfig())
    assert n_faces == n and integrality[:n].all()
    multi = [fs for fs in candidates.segment_faces if len(fs) >= 2]
    # One equality row per shared segment, with a -2 on its y variable.
    rows = matrix[: len(multi)].toarray()
    assert np.all(rows[:, n_faces: n_faces + len(multi)].sum(axis=1) == -2)


def _random_candidates():
    """The arrangement of eight random planes in a 6 m box, each cut only near six support
    points (margin 0.3 m)."""
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(8, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.uniform(-1, 1, 8)
    support = []
    for normal, offset in zip(normals, offsets):
        points = rng.uniform(-2, 2, (6, 3))
        support.append(points - np.outer(points @ normal + offset, normal))
    return generate_candidates(normals, offsets, support, np.array([[-3, -3, -3], [3, 3, 3.0]]), CandidateConfig(margin=0.3))


def _pairwise_problem(candidates, c, matrix, lo, hi, n_faces):
    """PolyFit's sharp rows, s_e - x_a - x_b >= -1 for each pair of faces of different planes at
    a shared segment, in place of `build_problem`'s (the same segment rows and variables)."""
    plane = [f.plane for f in candidates.faces]
    multi = [fs for fs in candidates.segment_faces if len(fs) >= 2]
    rows, owner = [], 0
    for fs in multi:
        pairs = [(a, b) for i, a in enumerate(fs) for b in fs[i + 1:] if plane[a] != plane[b]]
        for a, b in pairs:
            row = np.zeros(len(c))
            row[[a, b]] = -1.0
            row[n_faces + len(multi) + owner] = 1.0
            rows.append(row)
        owner += bool(pairs)
    matrix = np.vstack([matrix[: len(multi)].toarray(), np.array(rows)])
    return matrix, np.r_[lo[: len(multi)], np.full(len(rows), -1.0)], np.r_[hi[: len(multi)], np.full(len(rows), np.inf)]


def test_sharp_rows_follow_every_face_at_a_segment_of_several_planes():
    """One row s_e - x_f + (x of f's plane-mates at e) >= 0 per face at a shared segment whose
    faces span two or more planes, in the order (segment, its faces); faces with a lonely edge
    are fixed at 0."""
    # Segments of 2, 4 and 6 faces from one to three planes.
    candidates = _random_candidates()
    n = len(candidates.faces)
    energy = FaceEnergy(np.ones(n), np.zeros(n), np.ones(n), np.zeros(n), n, 10.0)
    c, integrality, lower, upper, matrix, lo, hi, n_faces = build_problem(candidates, energy, EnergyConfig())
    plane = [f.plane for f in candidates.faces]
    multi = [fs for fs in candidates.segment_faces if len(fs) >= 2]
    expected, owners = [], []
    for k, fs in enumerate(multi):
        if len({plane[f] for f in fs}) >= 2:
            owners.append(k)
            expected += [(len(owners) - 1, f, [g for g in fs if g != f and plane[g] == plane[f]]) for f in fs]
    assert {len(fs) for fs in multi} >= {2, 4, 6}
    assert any(len({plane[f] for f in fs}) == 3 for fs in multi) and any(mates for _, _, mates in expected)
    sharp = matrix[len(multi):].toarray()
    assert len(sharp) == len(expected) and len(c) == n_faces + len(multi) + len(owners)
    for row, (var, face, mates) in zip(sharp, expected):
        want = np.zeros(len(c))
        want[face] = -1.0
        want[mates] = 1.0
        want[n_faces + len(multi) + var] = 1.0
        assert np.array_equal(row, want)
    assert np.all(lo[len(multi):] == 0) and np.all(np.isinf(hi[len(multi):]))
    # Faces fixed out: those alone on an edge, then (repeatedly) those left alone once they are
    # out; written here as the plain loop over segments.
    out = set()
    while True:
        more = {live[0] for fs in candidates.segment_faces if len(live := [f for f in fs if f not in out]) == 1}
        if not more:
            break
        out |= more
    assert out >= {fs[0] for fs in candidates.segment_faces if len(fs) == 1}
    assert set(np.flatnonzero(upper[:n_faces] == 0)) == out


def test_time_limit_is_honoured_on_a_large_problem():
    rng = np.random.default_rng(0)
    n_planes = 28
    normals = rng.normal(size=(n_planes, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.uniform(-3, 3, n_planes)
    box = np.array([[-5, -5, -5], [5, 5, 5.0]])
    support = [np.array([[-5, -5, -5], [5, 5, 5.0]])] * n_planes
    candidates = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=100.0))
    n = len(candidates.faces)
    assert n > 2000
    energy = FaceEnergy(rng.uniform(0, 50, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 10 * n, 50.0)
    limit = 1.0
    start = time.perf_counter()
    try:
        selected, report = select_faces(candidates, energy, config=SelectConfig(time_limit=limit, grace=1.0))
        assert report.status in ("time_limit", "optimal")
    except Exception as exc:  # no incumbent in time is a typed failure, also within the limit
        assert type(exc).__name__ == "ReconstructionFailed"
    assert time.perf_counter() - start < limit + 1.0 + 0.5


def test_sharp_rows_keep_polyfits_optimum_with_a_bound_never_weaker():
    """The per-face sharp rows admit the same integer models as PolyFit's pairwise ones (equal
    optima on random energies) and their linear relaxation is never looser."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    candidates = _random_candidates()
    n = len(candidates.faces)
    rng = np.random.default_rng(1)
    tighter = 0
    for _ in range(5):
        energy = FaceEnergy(rng.uniform(0, 30, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 20 * n, 50.0)
        weights = EnergyConfig(complexity=rng.uniform(0.1, 2.0))
        c, integrality, lower, upper, matrix, lo, hi, n_faces = build_problem(candidates, energy, weights)
        pairwise = _pairwise_problem(candidates, c, matrix, lo, hi, n_faces)
        ours, polyfit = [], []
        for rows, row_lo, row_hi in ((matrix, lo, hi), pairwise):
            for kind in (integrality, np.zeros_like(integrality)):
                result = milp(c, integrality=kind, bounds=Bounds(lower, upper), constraints=[LinearConstraint(rows, row_lo, row_hi)])
                assert result.status == 0
                (ours if rows is matrix else polyfit).append(result.fun)
        assert abs(ours[0] - polyfit[0]) < 1e-7
        # A minimisation: a tighter relaxation has a larger (or equal) optimum.
        assert ours[1] >= polyfit[1] - 1e-9
        tighter += ours[1] > polyfit[1] + 1e-6
    assert tighter >= 1
