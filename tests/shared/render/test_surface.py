"""Canopy surface meshes from a top-down depth image (shared/render/surface.py)."""
import numpy as np
import pytest

from shared.render.surface import bake_box, depth_heights, surface_mesh


def test_bake_box_is_square_around_the_bounds():
    lo, side = bake_box([[0.0, 1.0, 10.0], [40.0, 20.0, 70.0]])
    assert side == pytest.approx(60.0)
    assert lo == pytest.approx([-10.0, 10.0])  # centred on x, exact on z
    with pytest.raises(ValueError, match="bounds"):
        bake_box([[0.0, 0.0, 0.0], [np.nan, 1.0, 1.0]])


def test_depth_maps_linearly_between_the_planes_and_empty_texels_are_uncovered():
    d = np.array([[0.0, 0.5], [1.0, 0.25]], np.float32)
    h, c = depth_heights(d, top=30.0, bottom=10.0)
    assert h[0, 0] == pytest.approx(30.0) and h[0, 1] == pytest.approx(20.0) and h[1, 1] == pytest.approx(25.0)
    assert c.tolist() == [[True, True], [False, True]]
    with pytest.raises(ValueError, match="square"):
        depth_heights(np.zeros((2, 3)), 1.0, 0.0)
    with pytest.raises(ValueError, match="top"):
        depth_heights(d, 0.0, 1.0)


def test_mesh_follows_the_crowns_and_leaves_empty_cells_out():
    rng = np.random.default_rng(3)
    n, cells = 64, 16
    heights = rng.uniform(5.0, 25.0, (n, n))
    covered = rng.random((n, n)) < 0.6
    covered[:, :16] = False                      # a clearing: the first 4 cell columns
    verts, tris = surface_mesh(heights, covered, lo=(100.0, 200.0), side=32.0, floor=0.0, cells=cells)
    assert verts.shape == ((cells + 1) ** 2, 5) and tris.dtype == np.uint32
    k = n // cells
    grid = verts[:, 1].reshape(cells + 1, cells + 1)
    for j in range(cells):
        for i in range(cells):
            block = np.where(covered[j * k:(j + 1) * k, i * k:(i + 1) * k], heights[j * k:(j + 1) * k, i * k:(i + 1) * k],
                             -np.inf)
            if np.isfinite(block.max()):  # each of the cell's corners lies within its crowns' height range
                assert grid[j:j + 2, i:i + 2].min() >= block[np.isfinite(block)].min() - 1e-4
    # a vertex takes the highest crown texel within half a cell of it
    j, i = 5, 9
    win = np.where(covered[j * k - 2:j * k + 2, i * k - 2:i * k + 2], heights[j * k - 2:j * k + 2, i * k - 2:i * k + 2],
                   -np.inf)
    assert grid[j, i] == pytest.approx(win.max(), abs=1e-4)
    # the clearing's cells have no triangles, every other cell two
    used_cells = {(int(a) // (cells + 1), int(a) % (cells + 1)) for a in tris[:, 0]}
    assert all(i >= 4 for _, i in used_cells) and len(tris) == 2 * (cells - 4) * cells
    # vertices span the box, row 0 (v = 0) at the largest z
    assert verts[:, 0].min() == pytest.approx(100.0) and verts[:, 0].max() == pytest.approx(132.0)
    assert verts[0, 2] == pytest.approx(232.0) and verts[0, 4] == pytest.approx(0.0)
    assert np.all(grid[:, :4] == 0.0), "a vertex with no crown around it sits on the floor"


def test_mesh_rejects_bad_shapes():
    h = np.zeros((8, 8))
    with pytest.raises(ValueError, match="divide"):
        surface_mesh(h, h > 0, (0, 0), 1.0, 0.0, cells=3)
    with pytest.raises(ValueError, match="square"):
        surface_mesh(h, np.zeros((8, 4), bool), (0, 0), 1.0, 0.0, cells=4)


def test_relief_darkens_gaps_and_the_side_away_from_the_sun():
    from shared.render.surface import height_normals, sky_openness, sun_openness
    h = np.zeros((64, 64))
    h[28:36, 28:36] = 8.0                                  # one crown, 8 m above a clearing, texels 0.5 m
    sky = sky_openness(h, 0.5)
    assert sky[32, 32] == pytest.approx(1.0) and sky[32, 26] < 0.95 and sky[32, 5] == pytest.approx(1.0)
    sun = sun_openness(h, 0.5, (1.0, 1.0, 0.0))            # from +x at 45 degrees
    assert sun[32, 24] == 0.0 and sun[32, 40] == 1.0, "the shadow falls on the side away from the sun"
    sun_z = sun_openness(h, 0.5, (0.0, 1.0, 1.0))          # from +z: rows run along -z, the shadow at larger rows
    assert sun_z[40, 32] == 0.0 and sun_z[24, 32] == 1.0
    assert np.all(sun_openness(h, 0.5, (0.0, -1.0, 0.3)) == 0.0), "the sun below the horizon lights nothing"
    n = height_normals(h, 0.5)
    assert n[32, 27, 0] < -0.5 and n[32, 36, 0] > 0.5 and n[32, 32, 1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="sun_dir"):
        sun_openness(h, 0.5, (0.0, 0.0, 0.0))


def test_cells_are_drawn_from_the_eye_side_first():
    from shared.render.surface import front_to_back_orders, order_for
    cells = 8
    heights = np.ones((16, 16))
    verts, tris = surface_mesh(heights, heights > 0, lo=(0.0, 0.0), side=8.0, floor=0.0, cells=cells)
    orders = front_to_back_orders(tris, cells)
    assert orders.shape == (8,) + tris.shape
    for o in orders:  # every order holds the same triangles
        assert sorted(map(tuple, o.tolist())) == sorted(map(tuple, tris.tolist()))
    for eye in [(30.0, 5.0, 4.0), (-30.0, 5.0, 4.0), (4.0, 5.0, 30.0), (4.0, 5.0, -30.0), (20.0, 5.0, -15.0)]:
        o = orders[order_for(eye, (0.0, 0.0), 8.0)]
        centre = verts[o.reshape(-1, 2, 3)[:, :, :].reshape(-1, 6)][:, :, [0, 2]].mean(1)   # per cell (x, z)
        d = np.hypot(centre[:, 0] - eye[0], centre[:, 1] - eye[2])
        assert d[0] <= d.min() + 1.5 and d[-1] >= d.max() - 1.5, f"eye {eye}: not front to back"
        assert np.corrcoef(np.arange(len(d)), d)[0, 1] > 0.6
