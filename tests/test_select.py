import time

import numpy as np
import pytest

from o3d_building.errors import ReconstructionFailed
from o3d_building.reconstruction.candidates import CandidateConfig, generate_candidates
from o3d_building.reconstruction.energy import EnergyConfig, FaceEnergy
from o3d_building.reconstruction.select import SelectConfig, build_problem, model_faces, select_faces, sliver_faces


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
    c, integrality, lower, upper, matrix, lo, hi, face_var = build_problem(candidates, energy, EnergyConfig(), merged=False)
    n_faces = len(face_var)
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
    c, integrality, lower, upper, matrix, lo, hi, face_var = build_problem(candidates, energy, EnergyConfig(), merged=False)
    n_faces = len(face_var)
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
        c, integrality, lower, upper, matrix, lo, hi, face_var = build_problem(candidates, energy, weights, merged=False)
        pairwise = _pairwise_problem(candidates, c, matrix, lo, hi, len(face_var))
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


def _box_face_energy(candidates, box, notched, deficit):
    """Support for the candidate faces on the surface of the box and of the notched box (each
    an `inside` test of points, (N, 3) -> (N,) bool): 100 points a square metre, but the faces
    of the box's surface that the notched box lacks hold ``deficit`` points fewer in all (the
    notched box then explains them better)."""
    centres = np.array([candidates.vertices[f.corners].mean(axis=0) for f in candidates.faces])
    normals = candidates.normals[[f.plane for f in candidates.faces]]
    area = np.array([f.area for f in candidates.faces])

    def on_surface(inside):
        return inside(centres + 0.01 * normals) != inside(centres - 0.01 * normals)

    box_only = on_surface(box) & ~on_surface(notched)
    support = np.where(on_surface(box) | on_surface(notched), 100.0 * area, 0.0)
    support[box_only] -= deficit * area[box_only] / area[box_only].sum()
    return FaceEnergy(support=support, covered=np.where(support > 0, area, 0.0), area=area, geometry=np.zeros(len(area)),
                      n_points=5200, box_area=100.0)


def _stepped_box():
    """The 4 x 3 x 2 m box's arrangement with two more planes, x = 3.9 and z = 1.9: besides the
    box it holds the box with a 0.1 m notch along its top edge at x = 4, whose step faces are
    0.1 m wide strips (slivers)."""
    normals = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1.0], [1, 0, 0], [0, 0, 1.0]])
    offsets = np.array([0.0, -4.0, 0.0, -3.0, 0.0, -2.0, -3.9, -1.9])
    corners = np.array([[x, y, z] for x in (0, 3.9, 4) for y in (0, 3) for z in (0, 1.9, 2)], dtype=float)
    support = [corners[np.isclose(corners @ n + d, 0)] for n, d in zip(normals, offsets)]
    box = np.stack([corners.min(axis=0), corners.max(axis=0)])
    candidates = generate_candidates(normals, offsets, support, box, CandidateConfig(margin=0.5))

    def in_box(p):
        return np.all((p > [0, 0, 0]) & (p < [4, 3, 2]), axis=1)

    def in_notched(p):
        return in_box(p) & ~((p[:, 0] > 3.9) & (p[:, 2] > 1.9))

    return candidates, in_box, in_notched


# The complexity term off: a step's sharp edges would otherwise outweigh what so small a
# notch can explain, and the box would win outright.
_NO_COMPLEXITY = EnergyConfig(complexity=0.0)


def test_model_faces_are_the_connected_parts_of_a_plane_with_their_area_and_perimeter():
    candidates, in_box, in_notched = _stepped_box()
    energy = _box_face_energy(candidates, in_box, in_notched, -50.0)  # the box's faces explain more
    selected, report = select_faces(candidates, energy, _NO_COMPLEXITY, SelectConfig(sliver_width=None))
    assert report.status == "optimal"
    part, area, perimeter = model_faces(candidates, selected)
    kept = np.unique(part[selected])
    assert len(kept) == 6  # the box's six faces, each made of several candidate pieces
    assert np.allclose(sorted(area[kept]), [6, 6, 8, 8, 12, 12])
    # A face's perimeter is its edges with the other faces: 2 (a + b) for an a x b rectangle.
    assert np.allclose(sorted(perimeter[kept]), [10, 10, 12, 12, 14, 14])
    assert not sliver_faces(candidates, selected).any()


def test_a_sliver_that_wins_by_a_hair_is_left_out_and_one_that_explains_points_is_kept():
    candidates, in_box, in_notched = _stepped_box()
    centres = np.array([candidates.vertices[f.corners].mean(axis=0) for f in candidates.faces])
    step_pieces = np.isclose(centres[:, 0], 3.9) | np.isclose(centres[:, 2], 1.9)
    # The notched box explains 2 of 5200 points more than the box (the box's end walls hold 2
    # points in the notch's corners, the rest of its own faces 4 fewer than their area gives):
    # it is the optimum, with a 0.1 m step along its top, whose wall and tread are 0.1 m wide.
    energy = _box_face_energy(candidates, in_box, in_notched, 4.0)
    kept, first = select_faces(candidates, energy, _NO_COMPLEXITY, SelectConfig(sliver_width=None))
    assert first.status == "optimal" and (kept & step_pieces).any()
    assert sliver_faces(candidates, kept).any()

    without, report = select_faces(candidates, energy, _NO_COMPLEXITY)
    assert report.status == "optimal" and report.slivers_removed == 2  # the step's wall and tread
    assert not (without & step_pieces).any() and not sliver_faces(candidates, without).any()
    assert first.objective < report.objective  # the optimum without the slivers costs more

    # A step that explains 30 points (over SelectConfig.sliver_support of the 5200) stays.
    explained = _box_face_energy(candidates, in_box, in_notched, 32.0)
    kept, report = select_faces(candidates, explained, _NO_COMPLEXITY)
    assert (kept & step_pieces).any() and report.slivers_removed == 0
    # Nor does a sliver go where leaving it out changes more of the model than sliver_change
    # allows (here 1.22 of 52 m^2, 2.3%).
    kept, report = select_faces(candidates, energy, _NO_COMPLEXITY, SelectConfig(sliver_change=0.02))
    assert (kept & step_pieces).any() and report.slivers_removed == 0
    assert select_faces(candidates, energy, _NO_COMPLEXITY, SelectConfig(sliver_change=0.03))[1].slivers_removed == 2


def test_full_solution_prices_a_selection_as_the_milp_does():
    """`full_solution` sets the segment and sharp variables of a face selection: at the
    optimal selection it is a feasible point of the MILP with the optimum's objective."""
    from o3d_building.reconstruction.select import full_solution

    candidates = _random_candidates()
    n = len(candidates.faces)
    rng = np.random.default_rng(2)
    energy = FaceEnergy(rng.uniform(0, 30, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 5 * n, 50.0)
    selected, report = select_faces(candidates, energy, config=SelectConfig(sliver_width=None))
    assert report.status == "optimal" and selected.any()
    problem = build_problem(candidates, energy, EnergyConfig())
    c, _, lower, upper, matrix, row_lo, row_hi, _ = problem
    x = full_solution(problem, selected)
    assert np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12)
    rows = matrix @ x
    assert np.all(rows >= row_lo - 1e-9) and np.all(rows <= row_hi + 1e-9)
    assert c @ x == pytest.approx(report.objective, abs=1e-9)


def test_the_merged_problem_has_the_full_problems_optima_and_prices():
    """Faces joined by a segment of two live faces share a variable, the others none: on random
    energies the merged MILP keeps the full one's optimal selection at its objective, prices
    any closed selection as the full one does, and is smaller."""
    from o3d_building.reconstruction.select import full_solution, solve_milp

    candidates = _random_candidates()
    n = len(candidates.faces)
    rng = np.random.default_rng(4)
    for _ in range(4):
        energy = FaceEnergy(rng.uniform(0, 30, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 5 * n, 50.0)
        weights = EnergyConfig(complexity=rng.uniform(0.1, 2.0))
        full, merged = (build_problem(candidates, energy, weights, merged=m) for m in (False, True))
        assert len(merged.c) < len(full.c) and merged.n_face_vars < n
        outcomes = [solve_milp(p, 10.0, 1e-9) for p in (full, merged)]
        assert all(o.status == "optimal" for o in outcomes)
        assert outcomes[0].objective == pytest.approx(outcomes[1].objective, abs=1e-9)
        selected = full.selection(outcomes[0].x)
        assert np.array_equal(selected, merged.selection(outcomes[1].x))
        prices = [p.c @ full_solution(p, selected) for p in (full, merged)]
        assert prices[0] == pytest.approx(prices[1], abs=1e-12)
    # Faces that share a variable and disagree: no start.
    pair = np.flatnonzero(np.bincount(merged.face_var[merged.face_var >= 0]) >= 2)[0]
    split = np.zeros(n, dtype=bool)
    split[np.flatnonzero(merged.face_var == pair)[0]] = True
    assert full_solution(merged, split) is None


def _random_problems(candidates, seed: int, count: int):
    """``count`` selection MILPs of ``candidates`` under random energies (seeded)."""
    n = len(candidates.faces)
    rng = np.random.default_rng(seed)
    for _ in range(count):
        energy = FaceEnergy(rng.uniform(0, 30, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 5 * n, 50.0)
        yield build_problem(candidates, energy, EnergyConfig(complexity=rng.uniform(0.1, 3.0)))


def test_an_integral_relaxation_is_the_milps_optimum_and_a_fractional_one_is_branched():
    """The linear relaxation first: integral, it is returned (no branch and bound); fractional,
    HiGHS's MIP decides, to the optimum the MIP alone finds. An empty problem selects nothing."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    from o3d_building.reconstruction.select import solve_milp

    candidates = _random_candidates()
    n = len(candidates.faces)
    messages = set()
    for problem in _random_problems(candidates, seed=5, count=12):
        outcome = solve_milp(problem, 10.0, 1e-9)
        reference = milp(problem.c, integrality=problem.integrality, bounds=Bounds(problem.lower, problem.upper),
                         constraints=[LinearConstraint(problem.matrix, problem.row_lower, problem.row_upper)])
        assert outcome.status == "optimal" and outcome.objective == pytest.approx(reference.fun, abs=1e-9)
        x = outcome.x[problem.integrality > 0]
        assert np.array_equal(x, np.round(x))
        messages.add(outcome.message == "integral linear relaxation")
    assert messages == {True, False}
    empty = build_problem(candidates, FaceEnergy(np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), n, 50.0), EnergyConfig())
    no_faces = empty._replace(c=np.zeros(0), integrality=np.zeros(0, dtype=int), lower=np.zeros(0), upper=np.zeros(0),
                              matrix=empty.matrix[:0, :0], row_lower=np.zeros(0), row_upper=np.zeros(0),
                              face_var=np.full(n, -1))
    outcome = solve_milp(no_faces, 10.0, 1e-9)
    assert outcome.status == "optimal" and not no_faces.selection(outcome.x).any()


def test_options_reach_the_branch_and_bound_and_an_unknown_one_is_refused():
    """HiGHS options given to `solve_milp` act on the branch and bound (presolve off finds the
    same optimum of a fractional problem); a name HiGHS does not know is a ValueError."""
    from o3d_building.reconstruction.select import solve_milp

    branched = 0
    for problem in _random_problems(_random_candidates(), seed=5, count=12):
        plain = solve_milp(problem, 10.0, 1e-9)
        if plain.message == "integral linear relaxation":
            continue
        branched += 1
        off = solve_milp(problem, 10.0, 1e-9, options={"presolve": "off", "mip_heuristic_run_feasibility_jump": False})
        assert off.status == "optimal" and off.objective == pytest.approx(plain.objective, abs=1e-9)
        with pytest.raises(ValueError, match="no_such_option"):
            solve_milp(problem, 10.0, 1e-9, options={"no_such_option": 1})
    assert branched


def test_a_start_is_kept_as_the_incumbent_of_a_solve_cut_short():
    """HiGHS stopped before its first own incumbent still returns the started selection, or a
    better one; without the start, the same solve finds none (a typed failure)."""
    candidates = _random_candidates()
    n = len(candidates.faces)
    rng = np.random.default_rng(3)
    energy = FaceEnergy(rng.uniform(0, 30, n), rng.uniform(0, 1, n), np.ones(n), rng.uniform(0, 0.3, n), 5 * n, 50.0)
    best, optimal = select_faces(candidates, energy, config=SelectConfig(sliver_width=None))
    short = SelectConfig(sliver_width=None, time_limit=1e-6)
    selected, report = select_faces(candidates, energy, config=short, start=best)
    assert report.objective <= optimal.objective + 1e-9
    assert report.status == "time_limit" and selected.any()
    with pytest.raises(ReconstructionFailed, match="no feasible selection"):
        select_faces(candidates, energy, config=short)



def test_without_highspy_the_selection_fails_typed_and_names_the_package(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "highspy", None)  # an import of it then raises ImportError
    candidates = _random_candidates()
    n = len(candidates.faces)
    energy = FaceEnergy(np.ones(n), np.ones(n), np.ones(n), np.zeros(n), n, 50.0)
    with pytest.raises(ReconstructionFailed, match="pip install highspy"):
        select_faces(candidates, energy)
