"""city.blocks: the LoD 1.3 block's parts, split where the roof jumps in height."""

import numpy as np
import pytest
import shapely

from o3d_building.city.blocks import StepConfig, height_tiers
from o3d_building.io.cityjson import stepped_geometry


def _roof(box, z, spacing=0.4, seed=0):
    """Points on a flat roof over ``box`` (x0, y0, x1, y1) at height ``z``, 5 cm noise."""
    x0, y0, x1, y1 = box
    x, y = np.meshgrid(np.arange(x0 + 0.1, x1, spacing), np.arange(y0 + 0.1, y1, spacing))
    noise = np.random.default_rng(seed).normal(0.0, 0.05, x.size)
    return np.column_stack([x.ravel(), y.ravel(), z + noise])


def test_a_tall_part_beside_a_low_annex_gives_two_parts_at_their_heights():
    main, annex = (0.0, 0.0, 10.0, 10.0), (10.0, 0.0, 16.0, 10.0)
    points = np.concatenate([_roof(main, 9.0), _roof(annex, 4.0, seed=1)])
    footprint = shapely.box(0.0, 0.0, 16.0, 10.0)
    parts = height_tiers(points, footprint)
    assert len(parts) == 2
    (high, z_high), (low, z_low) = parts
    assert z_high == pytest.approx(9.0, abs=0.1) and z_low == pytest.approx(4.0, abs=0.1)
    assert high.area == pytest.approx(100.0, rel=0.05) and low.area == pytest.approx(60.0, rel=0.08)
    # The parts partition the footprint: no overlap, nothing left out.
    assert high.intersection(low).area < 1e-6
    assert high.union(low).symmetric_difference(footprint).area < 1e-6


def test_a_roof_without_a_jump_or_with_only_a_chimney_is_one_part():
    footprint = shapely.box(0.0, 0.0, 12.0, 8.0)
    gentle = _roof((0.0, 0.0, 12.0, 8.0), 6.0)
    gentle[:, 2] += 0.2 * gentle[:, 0]  # a 2.4 m rise across: under the 3 m step
    assert [part.area for part, _ in height_tiers(gentle, footprint)] == pytest.approx([96.0])
    chimney = np.concatenate([_roof((0.0, 0.0, 12.0, 8.0), 6.0), _roof((5.0, 3.0, 6.0, 4.0), 10.0, seed=2)])
    parts = height_tiers(chimney, footprint)
    assert len(parts) == 1 and parts[0][1] == pytest.approx(6.0, abs=0.2)
    # Switched to a finer grain (a step of 1 m, single cells standing alone), the chimney stands.
    assert len(height_tiers(chimney, footprint, StepConfig(step=1.0, min_cells=1))) == 2
    assert height_tiers(np.zeros((0, 3)), footprint) == []


def test_the_stepped_block_is_a_compositesolid_of_closed_prisms():
    main, annex = (0.0, 0.0, 10.0, 10.0), (10.0, 0.0, 16.0, 10.0)
    points = np.concatenate([_roof(main, 9.0), _roof(annex, 4.0, seed=1)])
    parts = height_tiers(points, shapely.box(0.0, 0.0, 16.0, 10.0))
    geometry, vertices = stepped_geometry(parts, 0.0, np.zeros(3), 0.001)
    assert geometry["type"] == "CompositeSolid" and geometry["lod"] == "1.3" and len(geometry["boundaries"]) == 2
    vertices = np.asarray(vertices) * 0.001
    for solid, values in zip(geometry["boundaries"], geometry["semantics"]["values"]):
        shell = solid[0]
        assert len(values[0]) == len(shell)
        # Closed: every edge of the shell is used twice, once each way.
        edges = [(ring[k], ring[(k + 1) % len(ring)]) for surface in shell for ring in surface for k in range(len(ring))]
        assert sorted(edges) == sorted((b, a) for a, b in edges)
    tops = sorted({round(float(vertices[i, 2]), 3) for solid in geometry["boundaries"] for surface in solid[0]
                   for ring in surface for i in ring})
    assert tops[0] == 0.0 and len(tops) == 3
    with pytest.raises(ValueError, match="above the ground"):
        stepped_geometry([(shapely.box(0, 0, 1, 1), -1.0)], 0.0, np.zeros(3))
