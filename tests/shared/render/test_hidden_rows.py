"""Clip lines from a frame's depth: conservative against brute force, exact where they can be."""
import numpy as np
import pytest

from shared.render.camera import Camera
from shared.render.hidden_rows import (NO_CLIP, column_max_table, depth_cells, hidden_below, instance_bounds,
                                       reproject_cells, transform)


def test_depth_cells_keep_the_farthest_and_pad_far():
    d = np.zeros((10, 7), np.float32)
    d[3, 2] = 0.7
    c = depth_cells(d, 4)
    assert c.shape == (3, 2)
    assert c[0, 0] == pytest.approx(0.7) and c[1, 0] == 0.0
    assert np.all(c[:, 1] == 1.0) and np.all(c[2] == 1.0), "cells past the picture's edge pad far: they hide nothing"
    with pytest.raises(ValueError, match="cell"):
        depth_cells(d, 0)
    with pytest.raises(ValueError, match="depth"):
        depth_cells(np.zeros(5), 2)


def test_column_max_table_gives_every_range():
    rng = np.random.default_rng(1)
    cells = rng.random((5, 37)).astype(np.float32)
    t = column_max_table(cells)
    for a in range(37):
        for b in range(a, 37):
            lv = int(np.floor(np.log2(b - a + 1)))
            got = np.maximum(t[lv, :, a], t[lv, :, b - (1 << lv) + 1])
            assert np.array_equal(got, cells[:, a:b + 1].max(axis=1))


def _wall(nr=24, nc=32, wall_rows=12, wall_depth=0.3):
    """Cells of a screen whose bottom ``wall_rows`` rows are a wall at ``wall_depth``, the rest sky."""
    cells = np.ones((nr, nc), np.float32)
    cells[:wall_rows] = wall_depth
    return cells


def ndc_rect(c0, c1, r0, r1, nr=24, nc=32):
    """NDC rectangle of cell columns c0..c1 and rows r0..r1 (inclusive, inset half a cell)."""
    return [(c0 + 0.5) / nc * 2 - 1, (c1 + 0.5) / nc * 2 - 1, (r0 + 0.5) / nr * 2 - 1, (r1 + 0.5) / nr * 2 - 1]


def test_a_wall_hides_the_part_behind_it_and_nothing_in_front():
    t = column_max_table(_wall())
    extent = np.array([ndc_rect(4, 9, 2, 20),     # behind the wall, rising above it: cut at its top
                       ndc_rect(4, 9, 2, 20),     # the same, in front of the wall: nothing cut
                       ndc_rect(20, 24, 3, 10),   # behind and wholly below the wall's top: hidden
                       ndc_rect(20, 24, 14, 20)]) # behind, but above the wall: nothing cut
    nearest = np.array([0.5, 0.2, 0.5, 0.5])
    clip, hidden = hidden_below(t, extent, nearest, margin_px=2.0, cell=8)
    assert clip[0] == pytest.approx((12 * 8 - 2) / (24 * 8) * 2 - 1)
    assert list(hidden) == [False, False, True, False]
    assert clip[1] == NO_CLIP and clip[3] == NO_CLIP


def test_one_open_cell_across_the_object_stops_the_line_there():
    cells = _wall()
    cells[5, 7] = 1.0     # a hole in the wall, in the object's columns
    cells[3, 30] = 1.0    # and one beside them: no matter
    clip, hidden = hidden_below(column_max_table(cells), np.array([ndc_rect(4, 9, 0, 20)]), np.array([0.5]), 0.0, 8)
    assert clip[0] == pytest.approx(5 * 8 / (24 * 8) * 2 - 1) and not hidden[0]


def test_untestable_objects_are_never_cut():
    t = column_max_table(_wall())
    extent = np.array([ndc_rect(4, 9, 2, 20), [np.nan] * 4, [2.0, 3.0, -0.5, 0.5]])
    clip, hidden = hidden_below(t, extent, np.array([np.nan, 0.5, 0.5]))
    assert np.all(clip == NO_CLIP) and not hidden.any()
    with pytest.raises(ValueError, match="one row per object"):
        hidden_below(t, extent, np.array([0.5]))


def test_brute_force_agrees_on_random_depth():
    """The line never cuts a pixel whose depth is not nearer than the object, and stops at the first that is not."""
    rng = np.random.default_rng(7)
    cells = np.where(rng.random((24, 32)) < 0.9, rng.uniform(0.1, 0.4, (24, 32)), 1.0).astype(np.float32)
    t = column_max_table(cells)
    for _ in range(200):
        c0, r0 = rng.integers(0, 30), rng.integers(0, 20)
        c1, r1 = rng.integers(c0, 32), rng.integers(r0, 24)
        z = rng.uniform(0.1, 0.5)
        clip, hidden = hidden_below(t, np.array([ndc_rect(c0, c1, r0, r1)]), np.array([z]), 0.0, 8)
        run = r0
        while run < 24 and run <= r1 and cells[run, c0:c1 + 1].max() < z:
            run += 1
        assert hidden[0] == (run > r1)
        want = NO_CLIP if run == r0 else run * 8 / (24 * 8) * 2 - 1
        assert clip[0] == pytest.approx(want)


def yaw_points(points, row):
    """billboard.vert's instance transform of (J, 3) points for one row."""
    x, y, z, s, c, sn = row[:6]
    p = np.asarray(points, np.float64)
    return np.stack([c * p[:, 0] + sn * p[:, 2], p[:, 1], -sn * p[:, 0] + c * p[:, 2]], axis=1) * s + [x, y, z]


def test_instance_bounds_match_the_vertex_shader():
    cam = Camera(position=(0.0, 3.0, 12.0), target=(0.0, 2.0, 0.0), fov=50, near=0.1, far=200)
    vp = cam.projection(4 / 3) @ cam.view()
    rng = np.random.default_rng(3)
    cards = rng.uniform(-1.5, 1.5, (5, 4, 3)) + [0, 2, 0]
    yaw = rng.uniform(0, 2 * np.pi, 6)
    rows = np.column_stack([rng.uniform(-4, 4, 6), np.zeros(6), rng.uniform(-6, 2, 6), rng.uniform(0.7, 1.4, 6),
                            np.cos(yaw), np.sin(yaw), np.full(6, 0.5)])
    ext, near = instance_bounds(cards.reshape(-1, 3), rows, vp, group=4)
    assert ext.shape == (6, 5, 4) and near.shape == (6, 5)
    for i, row in enumerate(rows):
        for k in range(5):
            clip = np.c_[yaw_points(cards[k], row), np.ones(4)] @ vp.T
            ndc = clip[:, :3] / clip[:, 3:]
            want = [ndc[:, 0].min(), ndc[:, 0].max(), ndc[:, 1].min(), ndc[:, 1].max()]
            assert ext[i, k] == pytest.approx(want, abs=1e-4)
            assert near[i, k] == pytest.approx(ndc[:, 2].min() * 0.5 + 0.5, abs=1e-5)
    whole, whole_near = instance_bounds(cards.reshape(-1, 3), rows, vp)
    assert whole_near == pytest.approx(near.min(axis=1), abs=1e-6)
    behind = rows.copy()
    behind[:, 2] = 20.0  # behind the eye
    assert np.isnan(instance_bounds(cards.reshape(-1, 3), behind, vp)[1]).all()
    with pytest.raises(ValueError, match="divide"):
        instance_bounds(cards.reshape(-1, 3), rows, vp, group=3)


def test_transform_is_the_matrix_product():
    rng = np.random.default_rng(0)
    p, m = rng.random((50, 4)), rng.random((4, 4))
    assert transform(p, m) == pytest.approx(p @ m.T)
    assert transform(p[:, :3], m) == pytest.approx(p[:, :3] @ m[:, :3].T + m[:, 3])
    with pytest.raises(ValueError, match="transform"):
        transform(p[:, :2], m)


def test_reprojection_keeps_cells_in_place_and_uncovers_what_a_move_reveals():
    cam = Camera(position=(0.0, 2.0, 10.0), target=(0.0, 2.0, 0.0), fov=60, near=0.1, far=100)
    vp = cam.projection(4 / 3) @ cam.view()
    rng = np.random.default_rng(2)
    cells = rng.uniform(0.95, 0.999, (24, 32)).astype(np.float32)
    cells[:, :4] = 1.0
    assert np.array_equal(reproject_cells(cells, vp, vp), cells), "the same view gives the same cells"
    # turned to the left: what was at the left edge moves right, and the new left edge is unknown
    turned = Camera(position=(0.0, 2.0, 10.0), target=(-1.0, 2.0, 0.0), fov=60, near=0.1, far=100)
    out = reproject_cells(cells, vp, turned.projection(4 / 3) @ turned.view())
    assert np.all(out[:, 0] == 1.0), "nothing lands on the uncovered edge"
    assert (out < 1.0).mean() > 0.6
