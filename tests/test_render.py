"""Tests of the UAV camera (agent.render: renderer, camera, palette) on tiny synthetic scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.typing import NDArray

from agent.errors import ConfigError
from agent.render.camera import QUADRANTS, Camera, quadrant_images, quadrant_masks, quadrant_means
from agent.render.palette import DAY, LOW_LIGHT, fuel_base_colours, lighting_preset
from agent.render.renderer import (
    RenderScene,
    get_num_threads,
    render,
    render_pair,
    set_num_threads,
)

X0, Y0 = 400_000.0, 4_100_000.0  # grid corner, like a UTM easting/northing


def centre_xy(n: int, cell: float) -> tuple[float, float]:
    return X0 + n * cell / 2.0, Y0 - n * cell / 2.0


def cell_xy(n: int, cell: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cell-centre coordinates ``(x, y)`` of an ``n x n`` grid, each ``(y, x)``."""
    rows, cols = np.mgrid[0:n, 0:n].astype(np.float64)
    return X0 + (cols + 0.5) * cell, Y0 - (rows + 0.5) * cell


def make_scene(
    n: int = 41,
    cell: float = 10.0,
    *,
    elevation: NDArray[np.float64] | None = None,
    fuel: NDArray[np.int16] | None = None,
    arrival: NDArray[np.float64] | None = None,
    residence_s: float = 600.0,
    seed: int = 0,
) -> RenderScene:
    rng = np.random.default_rng(seed)
    if elevation is None:
        elevation = np.full((n, n), 500.0)
    if fuel is None:
        fuel = rng.choice(np.array([102, 142, 165], dtype=np.int16), size=(n, n))
    cover = np.where(fuel == 165, 50.0, 0.0)
    return RenderScene.from_layers(
        elevation_m=elevation,
        x_min_m=X0,
        y_max_m=Y0,
        cell_size_m=cell,
        fuel_model=fuel,
        canopy_cover_pct=cover,
        canopy_height_m=cover * 0.3,
        arrival_time_s=arrival,
        residence_time_s=np.full((n, n), residence_s),
    )


def disc_arrival(n: int, cell: float, cx: float, cy: float, radius_m: float) -> NDArray[np.float64]:
    """Arrival 0 inside a disc, NaN (never burns) outside."""
    x, y = cell_xy(n, cell)
    return np.where(np.hypot(x - cx, y - cy) <= radius_m, 0.0, np.nan)


def bilinear(
    a: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64], cell: float
) -> NDArray[np.float64]:
    """Independent numpy bilinear sampler on the cell-centred grid (clamped at the edges)."""
    ny, nx = a.shape
    fx = np.clip((x - X0) / cell - 0.5, 0, nx - 1 - 1e-9)
    fy = np.clip((Y0 - y) / cell - 0.5, 0, ny - 1 - 1e-9)
    j, i = fx.astype(int), fy.astype(int)
    wx, wy = fx - j, fy - i
    top = (1 - wx) * a[i, j] + wx * a[i, j + 1]
    bottom = (1 - wx) * a[i + 1, j] + wx * a[i + 1, j + 1]
    return np.asarray((1 - wy) * top + wy * bottom, dtype=np.float64)


def luminance(rgb: NDArray[np.uint8]) -> NDArray[np.float64]:
    weights = np.array([0.2126, 0.7152, 0.0722])
    return np.asarray(np.asarray(rgb, dtype=np.float64) @ weights, dtype=np.float64)


def saturation(rgb: NDArray[np.uint8]) -> NDArray[np.float64]:
    c = np.asarray(rgb, dtype=np.float64)
    return np.asarray(c.max(axis=-1) - c.min(axis=-1), dtype=np.float64)


# ---------------------------------------------------------------------------------------------


def test_burning_patch_below_nadir_matches_projected_mask() -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    arrival = disc_arrival(n, cell, cx, cy, 45.0)
    scene = make_scene(n, cell, arrival=arrival)
    cam = Camera(cx + 3.0, cy - 2.0, 600.0, yaw_deg=0.0, pitch_deg=-90.0)
    res = render(scene, cam, 10.0)
    assert res.fire_mask[31:33, 31:33].all()
    assert not res.fire_mask[[0, 0, -1, -1], [0, -1, 0, -1]].any()
    # Expected mask: project every pixel ray onto the flat ground, interpolate arrival there.
    rays = cam.ray_directions()
    t = (500.0 - 600.0) / rays[..., 2]
    gx, gy = cam.x_m + t * rays[..., 0], cam.y_m + t * rays[..., 1]
    ta = bilinear(np.nan_to_num(arrival, nan=1e20), gx, gy, cell)
    expected = ta <= 10.0
    assert expected.sum() > 200
    assert np.mean(res.fire_mask == expected) > 0.995
    np.testing.assert_allclose(res.depth_m, t, rtol=2e-3)
    fire = res.rgb[res.fire_mask].astype(int)
    assert (fire[:, 0] > 180).all()
    assert (fire[:, 0] > fire[:, 1]).all()
    assert (fire[:, 1] > fire[:, 2]).all()
    assert (fire[:, 0] - fire[:, 2] > 120).all()  # saturated orange-yellow
    other = res.rgb[~res.fire_mask].astype(int)
    assert (other[:, 0] - other[:, 2] < 110).all()


def test_front_advances_smoothly_between_cells() -> None:
    n, cell = 41, 30.0
    cx, cy = centre_xy(n, cell)
    x, y = cell_xy(n, cell)
    arrival = np.hypot(x - cx, y - cy) / 1.0  # 1 m/s radial spread from the centre
    scene = make_scene(n, cell, arrival=arrival, residence_s=60.0)
    cam = Camera(cx, cy, 500.0 + 250.0)
    counts = []
    radii = []
    for t_s in (100.0, 105.0, 150.0):
        res = render(scene, cam, t_s)
        reached = res.fire_state >= 1
        counts.append(int(reached.sum()))
        rr, cc = np.nonzero(res.fire_mask)
        radii.append(float(np.hypot(rr - 31.5, cc - 31.5).mean()))
        assert res.fire_mask.any()
        assert (res.fire_state == 2).any()
    # 5 s = 5 m, a sixth of a cell: the front still moves (sub-cell interpolation).
    assert counts[0] < counts[1] < counts[2]
    assert radii[0] < radii[1] < radii[2]


def test_camera_pointed_away_sees_no_fire() -> None:
    n, cell = 61, 10.0
    cx, cy = centre_xy(n, cell)
    arrival = disc_arrival(n, cell, cx, cy + 150.0, 60.0)  # fire 150 m north of the centre
    scene = make_scene(n, cell, arrival=arrival)
    toward = render(scene, Camera(cx, cy, 560.0, yaw_deg=0.0, pitch_deg=-45.0), 5.0)
    away = render(scene, Camera(cx, cy, 560.0, yaw_deg=180.0, pitch_deg=-45.0), 5.0)
    below = render(scene, Camera(cx, cy, 560.0), 5.0)
    assert toward.fire_pixel_count > 50
    assert away.fire_pixel_count == 0
    assert below.fire_pixel_count == 0


def test_ridge_hides_fire_from_angled_view() -> None:
    n, cell = 61, 10.0
    cx, cy = centre_xy(n, cell)
    arrival = disc_arrival(n, cell, cx, cy + 200.0, 50.0)
    _, y = cell_xy(n, cell)
    ridge = 500.0 + 150.0 * np.exp(-(((y - (cy + 80.0)) / 15.0) ** 2))
    flat = make_scene(n, cell, arrival=arrival)
    hilly = make_scene(n, cell, arrival=arrival, elevation=ridge)
    cam = Camera(cx, cy, 560.0, yaw_deg=0.0, pitch_deg=-20.0)
    assert render(flat, cam, 5.0).fire_pixel_count > 20
    assert render(hilly, cam, 5.0).fire_pixel_count == 0


def test_hillshade_sunlit_slope_is_brighter() -> None:
    n, cell = 41, 10.0
    x, _ = cell_xy(n, cell)
    cx, cy = centre_xy(n, cell)
    # A north-south ridge: the west face looks toward the afternoon sun (azimuth 225).
    elev = 800.0 - 0.8 * np.abs(x - cx)
    scene = make_scene(n, cell, elevation=elev, fuel=np.full((n, n), 102, dtype=np.int16))
    res = render(scene, Camera(cx, cy, 1000.0), 0.0, lighting=DAY)
    lum = luminance(res.rgb)
    assert lum[:, :28].mean() > lum[:, 36:].mean() + 20.0


def test_smoke_greys_the_angled_view() -> None:
    n, cell = 61, 10.0
    cx, cy = centre_xy(n, cell)
    _, y = cell_xy(n, cell)
    fuel = np.where((y // 40) % 2 == 0, 102, 98).astype(np.int16)  # grass and water stripes
    scene = make_scene(n, cell, fuel=fuel)
    smoke = np.full((n, n), 4.0e-4, dtype=np.float32)  # vertical optical depth 1.8
    cam = Camera(cx, cy - 100.0, 620.0, yaw_deg=0.0, pitch_deg=-45.0)
    clear = render(scene, cam, 0.0)
    smoky = render(scene, cam, 0.0, smoke)
    assert (clear.smoke_optical_depth == 0.0).all()
    assert smoky.smoke_optical_depth.min() > 0.1
    assert luminance(smoky.rgb).std() < 0.8 * luminance(clear.rgb).std()
    assert saturation(smoky.rgb).mean() < 0.8 * saturation(clear.rgb).mean()
    # Longer paths through the layer (toward the top of the image) are thicker.
    assert smoky.smoke_optical_depth[0].mean() > smoky.smoke_optical_depth[-1].mean()


def test_distant_plume_is_visible_but_nadir_shows_no_fire() -> None:
    n, cell = 100, 30.0
    x, y = cell_xy(n, cell)
    fx, fy = X0 + 1500.0, Y0 - 900.0
    arrival = disc_arrival(n, cell, fx, fy, 60.0)
    scene = make_scene(n, cell, arrival=arrival)
    r2 = (x - fx) ** 2 + (y - fy) ** 2
    smoke = (2.0e-3 * np.exp(-r2 / (2 * 200.0**2))).astype(np.float32)
    # Spawn 1 km south of the fire, 120 m above ground, facing it.
    pair = render_pair(scene, (fx, fy - 1000.0, 620.0), 0.0, 30.0, smoke)
    clear = render_pair(scene, (fx, fy - 1000.0, 620.0), 0.0, 30.0, None)
    assert pair.top.fire_pixel_count == 0
    assert pair.top.smoke_optical_depth.max() < 0.05
    thick = pair.angled.smoke_optical_depth > 1.0
    assert thick.sum() >= 40
    sat_smoke, sat_clear = saturation(pair.angled.rgb), saturation(clear.angled.rgb)
    assert (sat_smoke[thick] < sat_clear[thick] - 10).mean() > 0.9
    assert sat_smoke[thick].mean() < 25.0  # grey-white
    assert sat_smoke[~thick].mean() > sat_smoke[thick].mean() + 10  # stands out
    # The fire mask is ground truth: smoke does not change it.
    np.testing.assert_array_equal(pair.angled.fire_mask, clear.angled.fire_mask)


def test_low_light_is_darker_except_flames() -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    scene = make_scene(n, cell, arrival=disc_arrival(n, cell, cx, cy, 50.0))
    cam = Camera(cx, cy - 40.0, 560.0, pitch_deg=-60.0)
    day = render(scene, cam, 10.0, lighting=DAY)
    dusk = render(scene, cam, 10.0, lighting=LOW_LIGHT)
    np.testing.assert_array_equal(day.fire_mask, dusk.fire_mask)
    assert day.fire_pixel_count > 100
    lum_day, lum_dusk = luminance(day.rgb), luminance(dusk.rgb)
    unburnt = ~day.fire_mask
    assert (lum_dusk[unburnt] < lum_day[unburnt]).all()
    assert lum_dusk[unburnt].mean() < 0.4 * lum_day[unburnt].mean()
    assert lum_dusk[day.fire_mask].mean() > 0.9 * lum_day[day.fire_mask].mean()
    assert dusk.rgb[dusk.fire_mask][:, 0].min() > 180


def test_render_is_deterministic() -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    smoke = np.random.default_rng(3).uniform(0, 5e-4, (n, n)).astype(np.float32)
    args = (cx + 7.0, cy - 3.0, 590.0)
    a = render_pair(
        make_scene(n, cell, arrival=disc_arrival(n, cell, cx, cy, 40.0)),
        args,
        33.0,
        12.0,
        smoke,
        LOW_LIGHT,
    )
    b = render_pair(
        make_scene(n, cell, arrival=disc_arrival(n, cell, cx, cy, 40.0)),
        args,
        33.0,
        12.0,
        smoke,
        LOW_LIGHT,
    )
    for va, vb in ((a.top, b.top), (a.angled, b.angled)):
        for f in dataclasses.fields(va):
            np.testing.assert_array_equal(getattr(va, f.name), getattr(vb, f.name))


def test_two_render_threads_give_the_one_thread_images_bit_for_bit() -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    scene = make_scene(n, cell, arrival=disc_arrival(n, cell, cx, cy, 40.0))
    smoke = np.random.default_rng(5).uniform(0, 5e-4, (n, n)).astype(np.float32)
    poses = [((cx + 7.0, cy - 3.0, 590.0), 33.0), ((cx - 150.0, cy + 90.0, 700.0), 250.0)]
    before = get_num_threads()  # 1 unless this process trained with two threads
    try:
        set_num_threads(1)
        one = [render_pair(scene, pos, yaw, 12.0, smoke, size=37) for pos, yaw in poses]
        set_num_threads(5)  # at most two: the two views
        assert get_num_threads() == 2
        two = [render_pair(scene, pos, yaw, 12.0, smoke, size=37) for pos, yaw in poses]
    finally:
        set_num_threads(before)
    for a, b in zip(one, two, strict=True):
        assert a.top.fire_pixel_count > 0  # a view with fire, sky and ground rows
        for va, vb in ((a.top, b.top), (a.angled, b.angled)):
            for f in dataclasses.fields(va):
                np.testing.assert_array_equal(getattr(va, f.name), getattr(vb, f.name))
    with pytest.raises(ConfigError, match="render threads"):
        set_num_threads(0)


def test_a_ray_marched_beside_its_row_hits_where_it_hits_alone() -> None:
    """The marcher steps a row's rays side by side; no ray's result may depend on another's."""
    from agent.render.renderer import _STATE_SIZE, _march_rays, _prepare_smoke, _view_job

    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    ridge = 500.0 + 120.0 * np.exp(-(((np.arange(n) - 25) / 3.0) ** 2))[None, :].repeat(n, 0)
    scene = make_scene(n, cell, elevation=ridge, arrival=disc_arrival(n, cell, cx, cy, 40.0))
    smoke = np.zeros((n, n), np.float32)
    smoke[10:30, 5:35] = 4e-4  # a plume the rays cross
    smoke, box = _prepare_smoke(scene, smoke)
    cam = Camera(cx - 120.0, cy, 640.0, yaw_deg=80.0, pitch_deg=-30.0, width=48, height=48)
    job = _view_job(scene, cam, 12.0, smoke, box, DAY)
    layers = job.layers
    rays = cam.ray_directions().reshape(-1, 3).astype(np.float64)  # every pixel, one batch
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    m = rays.shape[0]

    def march(batch: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        k = batch.shape[0]
        tau, t_hit = np.empty(k), np.empty(k)
        _march_rays(
            layers.elevation_m, layers.block_slope, layers.smoke_kg_m2, job.geo,
            job.cam.origin_m, np.ascontiguousarray(batch), job.cam.pixel_per_m,
            np.empty((k, _STATE_SIZE)), np.empty(k, np.int64), tau, t_hit,
        )  # fmt: skip
        return tau, t_hit

    tau_all, hit_all = march(rays)
    alone = [march(rays[k : k + 1]) for k in range(m)]
    np.testing.assert_array_equal(tau_all, [a[0][0] for a in alone])
    np.testing.assert_array_equal(hit_all, [a[1][0] for a in alone])
    assert (hit_all < 0).any()
    assert (hit_all > 0).any()
    assert (tau_all > 0).any()
    assert np.unique(np.round(hit_all)).size > 100
    shuffled = np.random.default_rng(0).permutation(m)
    tau_s, hit_s = march(rays[shuffled])  # any neighbours, same answers
    np.testing.assert_array_equal(tau_s, tau_all[shuffled])
    np.testing.assert_array_equal(hit_s, hit_all[shuffled])


def test_shapes_and_dtypes_non_square() -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    res = render(make_scene(n, cell), Camera(cx, cy, 600.0, 10.0, -30.0, 70.0, 48, 32), 0.0)
    assert res.rgb.shape == (32, 48, 3)
    assert res.rgb.dtype == np.uint8
    assert res.fire_mask.shape == (32, 48)
    assert res.fire_mask.dtype == np.bool_
    assert res.fire_state.dtype == np.int8
    assert res.smoke_optical_depth.dtype == np.float32
    assert res.depth_m.dtype == np.float32
    # Pitch -30 with a 70 degree fov: the top rows look above the horizon (sky, no hit).
    assert (res.fire_state[0] == -1).all()
    assert np.isinf(res.depth_m[0]).all()
    assert np.isfinite(res.depth_m[-1]).all()
    pair = render_pair(make_scene(n, cell), (cx, cy, 600.0), 0.0, 0.0, size=24, fov_deg=60.0)
    assert pair.top.rgb.shape == pair.angled.rgb.shape == (24, 24, 3)


@pytest.mark.parametrize(("h", "w"), [(64, 64), (7, 7), (6, 10)])
def test_quadrant_masks_partition_the_image(h: int, w: int) -> None:
    masks = quadrant_masks(h, w)
    assert masks.shape == (4, h, w)
    np.testing.assert_array_equal(masks.sum(axis=0), 1)
    if h == w and h % 2 == 0:
        assert (masks.reshape(4, -1).sum(axis=1) == h * w // 4).all()
    f, r, b, left = (masks[QUADRANTS.index(q)] for q in ("forward", "right", "backward", "left"))
    assert f[0, w // 2]
    assert b[h - 1, w // 2]
    assert r[h // 2, w - 1]
    assert left[h // 2, 0]
    # Half-turn symmetry (the clockwise tie rule is rotation invariant); the centre pixel of an
    # odd-sized image goes to forward.
    centre = np.zeros((h, w), dtype=bool)
    if h % 2 and w % 2:
        centre[h // 2, w // 2] = True
        assert f[centre].all()
    np.testing.assert_array_equal(f & ~centre, b[::-1, ::-1])
    np.testing.assert_array_equal(r, left[::-1, ::-1])


@pytest.mark.parametrize(
    ("yaw", "expected"), [(90.0, "right"), (270.0, "left"), (0.0, "backward"), (180.0, "forward")]
)
def test_fire_south_of_uav_scores_in_heading_quadrant(yaw: float, expected: str) -> None:
    n, cell = 41, 10.0
    cx, cy = centre_xy(n, cell)
    scene = make_scene(n, cell, arrival=disc_arrival(n, cell, cx, cy - 70.0, 30.0))
    res = render(scene, Camera(cx, cy, 600.0, yaw_deg=yaw), 1.0)
    scores = quadrant_means(res.fire_mask)
    assert scores.shape == (4,)
    assert QUADRANTS[int(np.argmax(scores))] == expected
    assert scores.max() > 0.1
    assert sorted(scores)[-2] == 0.0
    imgs = quadrant_images(res.rgb)
    keep = quadrant_masks(64, 64)[QUADRANTS.index(expected)]
    np.testing.assert_array_equal(imgs[QUADRANTS.index(expected)][keep], res.rgb[keep])
    assert (imgs[QUADRANTS.index(expected)][~keep] == 0).all()


def test_camera_basis_is_orthonormal_and_nadir_up_is_heading() -> None:
    for yaw, pitch in ((0.0, -90.0), (37.0, -45.0), (250.0, 10.0)):
        basis = Camera(0.0, 0.0, 0.0, yaw, pitch).basis()
        np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    fwd, right, up = Camera(0.0, 0.0, 0.0, 90.0, -90.0).basis()
    np.testing.assert_allclose(fwd, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(up, [1, 0, 0], atol=1e-12)  # heading east
    np.testing.assert_allclose(right, [0, -1, 0], atol=1e-12)  # right of east is south
    rays = Camera(0.0, 0.0, 0.0, 0.0, -45.0, 90.0, 2, 2).ray_directions()
    assert (rays[0, :, 2] > rays[1, :, 2]).all()  # top row looks higher


def test_palette_and_presets() -> None:
    codes = np.array([[101, 145, 165, 98, 92, 91]], dtype=np.int16)
    rgb = fuel_base_colours(codes, np.zeros(codes.shape), np.zeros(codes.shape))
    grass, shrub, timber, water, snow, urban = rgb[0]
    assert grass[0] > grass[2]  # yellow-tan
    assert grass[1] > grass[2]
    assert water[2] > max(water[0], water[1])
    assert snow.min() > 0.9
    assert np.ptp(urban) < 0.05  # grey
    assert timber[1] > timber[0]
    assert timber.sum() < shrub.sum() < grass.sum()
    dense = fuel_base_colours(codes, np.full(codes.shape, 90.0), np.full(codes.shape, 30.0))
    assert dense[0, 0].sum() < grass.sum()  # canopy darkens
    np.testing.assert_array_equal(dense[0, 3], water)  # no canopy on water
    assert lighting_preset("low_light") is LOW_LIGHT
    with pytest.raises(ConfigError, match="unknown lighting preset"):
        lighting_preset("noon")


def test_bad_inputs_raise_config_errors() -> None:
    n, cell = 11, 10.0
    scene = make_scene(n, cell)
    cx, cy = centre_xy(n, cell)
    with pytest.raises(ConfigError, match="smoke column load has shape"):
        render(scene, Camera(cx, cy, 600.0), 0.0, np.zeros((n, n + 1), dtype=np.float32))
    elev = np.full((n, n), 500.0)
    elev[2, 3] = np.nan
    with pytest.raises(ConfigError, match="NaN"):
        make_scene(n, cell, elevation=elev)
    with pytest.raises(ConfigError, match="fov_deg"):
        Camera(cx, cy, 600.0, fov_deg=180.0)
    # NaN and negative smoke are treated as clear air rather than poisoning the image.
    smoke = np.full((n, n), np.nan, dtype=np.float32)
    smoke[0, 0] = -1.0
    res = render(scene, Camera(cx, cy, 600.0), 0.0, smoke)
    np.testing.assert_array_equal(res.rgb, render(scene, Camera(cx, cy, 600.0), 0.0).rgb)


def test_from_twin_layers_matches_from_layers() -> None:
    n, cell = 21, 30.0
    rng = np.random.default_rng(5)
    elev = 600.0 + rng.normal(0, 3, (n, n))
    fuel = np.full((n, n), 102, dtype=np.int16)
    cx, cy = centre_xy(n, cell)
    arrival = disc_arrival(n, cell, cx, cy, 100.0)
    x, y = cell_xy(n, cell)
    layers: dict[str, NDArray[np.generic]] = {
        "elevation": elev,
        "fuel_model": fuel,
        "arrival_time": arrival,
    }
    a = RenderScene.from_twin_layers(layers, x[0], y[:, 0], smoke_layer_top_m=500.0)
    b = RenderScene.from_layers(
        elevation_m=elev,
        x_min_m=X0,
        y_max_m=Y0,
        cell_size_m=cell,
        fuel_model=fuel,
        arrival_time_s=arrival,
        smoke_layer_top_m=500.0,
    )
    assert a.x_min_m == pytest.approx(X0)
    assert a.y_max_m == pytest.approx(Y0)
    assert a.cell_size_m == pytest.approx(cell)
    cam = Camera(cx, cy, 800.0, 30.0, -60.0)
    np.testing.assert_array_equal(render(a, cam, 1.0).rgb, render(b, cam, 1.0).rgb)
    with pytest.raises(ConfigError, match="lack 'fuel_model'"):
        RenderScene.from_twin_layers({"elevation": elev}, x[0], y[:, 0])
    with pytest.raises(ConfigError, match="regular north-up"):
        RenderScene.from_twin_layers(layers, x[0], y[::-1, 0])


@pytest.mark.parametrize("agl_m", [150.0, 900.0])
def test_smoke_optical_depth_follows_beer_lambert(agl_m: float) -> None:
    n, cell, load = 81, 30.0, 2.0e-4  # kg m-2
    scene = RenderScene.from_layers(
        elevation_m=np.full((n, n), 500.0),
        x_min_m=X0,
        y_max_m=Y0,
        cell_size_m=cell,
        fuel_model=np.full((n, n), 102, dtype=np.int16),
        smoke_layer_top_m=400.0,
        mass_extinction_m2_g=4.0,
    )
    cx, cy = centre_xy(n, cell)
    cam = Camera(cx, cy, 500.0 + agl_m, 20.0, -70.0)
    smoke = np.full((n, n), load, dtype=np.float32)
    smoky, clear = render(scene, cam, 0.0, smoke), render(scene, cam, 0.0)
    path_in_layer = min(agl_m, 400.0) / -cam.ray_directions()[..., 2]
    expected = 4.0e3 * load / 400.0 * path_in_layer  # Q [m2 kg-1] * M / H * path
    ground = np.isfinite(smoky.depth_m)  # rays that leave the grid first see less smoke
    assert ground.mean() > 0.5
    np.testing.assert_allclose(smoky.smoke_optical_depth[ground], expected[ground], rtol=0.01)
    trans = np.exp(-expected)[..., None]
    blend = trans * clear.rgb + (1.0 - trans) * 255.0 * np.asarray(DAY.smoke_rgb)
    assert np.abs(smoky.rgb - blend)[ground].max() <= 1.5


def test_sky_gradient_and_nonfinite_time() -> None:
    n, cell = 11, 10.0
    scene = make_scene(n, cell)
    cx, cy = centre_xy(n, cell)
    up = render(scene, Camera(cx, cy, 600.0, 0.0, 60.0, 60.0, 8, 8), 0.0, lighting=DAY)
    assert (up.fire_state == -1).all()
    blue = up.rgb[..., 2].astype(int) - up.rgb[..., 0].astype(int)
    assert blue.min() > 0  # blue sky
    assert blue[0].mean() > blue[-1].mean()  # deeper blue toward the zenith
    with pytest.raises(ConfigError, match="finite"):
        render(scene, Camera(cx, cy, 600.0), float("nan"))


def test_planar_front_position_is_sub_cell() -> None:
    n, cell, speed = 21, 30.0, 1.0  # a front moving east at 1 m/s from the west edge
    x, _ = cell_xy(n, cell)
    scene = make_scene(n, cell, arrival=(x - X0) / speed, residence_s=1000.0)
    # Nadir camera 120 m up over x = X0 + 60 m: the image spans X0 - 60 m .. X0 + 180 m.
    cam = Camera(X0 + 60.0, Y0 - 300.0, 620.0, yaw_deg=0.0)
    footprint = 240.0 / 64
    cols_x = X0 - 60.0 + (np.arange(64) + 0.5) * footprint
    # Between cell centres (45 m and 75 m): a nearest-cell renderer would not move at all.
    for t_s in (50.0, 55.0, 60.0, 70.0):
        burning = render(scene, cam, t_s).fire_state >= 1
        assert (burning == burning[:1]).all()  # a north-south front: every row alike
        front_x = cols_x[burning[0]].max() + footprint / 2
        assert front_x - X0 == pytest.approx(speed * t_s, abs=footprint)


def test_quadrant_patches_are_the_halves_toward_each_edge() -> None:
    from agent.render.camera import quadrant_patches

    img = np.zeros((64, 64, 3), np.uint8)
    img[5, 40] = 255  # ahead and to the right of the centre
    patches = quadrant_patches(img)
    assert patches.shape == (4, 64, 64, 3)
    lit = [int(np.count_nonzero(p[..., 0])) for p in patches]  # forward, right, backward, left
    assert lit == [2, 2, 0, 0]  # in the top half and the right half; stretched 2x
    assert patches[0][10, 40, 0] == patches[0][11, 40, 0] == 255  # rows repeated
    assert patches[1][5, 16, 0] == patches[1][5, 17, 0] == 255  # columns repeated
    with pytest.raises(ConfigError, match="even size"):
        quadrant_patches(np.zeros((63, 64, 3), np.uint8))
