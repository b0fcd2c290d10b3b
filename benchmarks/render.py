"""Renderer benchmark and sample frames.

Builds a seeded synthetic twin (fractal terrain 12 km x 12 km at 30 m, FBFM40 fuels with canopy,
a wind-driven fire with an elliptical arrival-time field and a smoke plume downwind), then:

1. times the first call (numba compile or cache load) separately;
2. times ``render_pair`` (nadir + 45 degree view, 64 x 64) at the fire front, 100 m and 1 km
   away, with and without smoke, one core, then the same calls on two threads (wall time and
   the ratio: ``agent.render.renderer.set_num_threads(2)``);
3. times a pure-numpy reference renderer of the nadir view (fixed-point ray/heightfield
   intersection, hillshade, fire state) measured in the same run, and prints the ratio;
4. writes sample PNGs (day, low light, distant smoke) to ``.bench/render/`` (64 x 64 frames
   scaled x4, and 256 x 256 renders) for a human to look at.

Run: ``python benchmarks/render.py [--frames N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from agent.render.camera import Camera
from agent.render.palette import DAY, LOW_LIGHT
from agent.render.renderer import RenderScene, render, render_pair, set_num_threads

CELL = 30.0
Pose = tuple[float, float, float]
Smoke = NDArray[np.float32] | None
N = 400


def fractal_terrain(n: int, rng: np.random.Generator) -> NDArray[np.float32]:
    """Spectral-synthesis terrain (power-law spectrum, beta = 2.2), metres."""
    kx = np.fft.fftfreq(n)[None, :]
    ky = np.fft.fftfreq(n)[:, None]
    k = np.hypot(kx, ky)
    k[0, 0] = 1.0
    amp = k**-2.2
    amp[0, 0] = 0.0
    phase = rng.uniform(0, 2 * np.pi, (n, n))
    field = np.real(np.fft.ifft2(amp * np.exp(1j * phase)))
    field = (field - field.min()) / (field.max() - field.min())
    return np.asarray(900.0 + 1000.0 * field, dtype=np.float32)


def synthetic_twin(seed: int = 7) -> tuple[RenderScene, NDArray[np.float32], tuple[float, float]]:
    """A scene, its smoke at the sample time, and the ignition point (x, y)."""
    rng = np.random.default_rng(seed)
    elev = fractal_terrain(N, rng)
    yy, xx = np.mgrid[0:N, 0:N].astype(np.float64)
    noise = (fractal_terrain(N, rng) - 900.0) / 1000.0 + 1.0
    fuel = np.full((N, N), 102, dtype=np.int16)  # GR2
    fuel[noise > 1.55] = 142  # SH2
    fuel[noise > 1.75] = 165  # TU5
    fuel[elev > 1650] = 183  # TL3
    fuel[elev < 960] = 98  # water in the lowest hollows
    road = np.abs(yy - 0.35 * xx - 240) < 1.0
    fuel[road] = 91
    cover = np.where(np.isin(fuel, (165, 183)), 35 + 45 * (noise - 1.0), 0.0)
    height = np.where(cover > 0, 18.0, 0.0)
    # Wind-driven ellipse from the ignition, spreading toward the east-north-east.
    iy, ix = 200.0, 170.0
    dx, dy = (xx - ix) * CELL, (iy - yy) * CELL
    head = np.deg2rad(70.0)
    along = dx * np.sin(head) + dy * np.cos(head)
    across = dx * np.cos(head) - dy * np.sin(head)
    r_head, r_back, r_flank = 0.9, 0.15, 0.3
    r_along = np.where(along > 0, r_head, r_back)
    arrival = np.sqrt((along / r_along) ** 2 + (across / r_flank) ** 2) * (0.9 + 0.2 * noise)
    burnable = ~np.isin(fuel, (91, 98))
    arrival = np.where(burnable, arrival, np.nan).astype(np.float32)
    residence = np.where(fuel == 102, 90.0, 240.0).astype(np.float32)
    scene = RenderScene.from_layers(
        elevation_m=elev,
        x_min_m=500_000.0,
        y_max_m=4_300_000.0,
        cell_size_m=CELL,
        fuel_model=fuel,
        canopy_cover_pct=cover,
        canopy_height_m=height,
        arrival_time_s=arrival,
        residence_time_s=residence,
        smoke_layer_top_m=800.0,
    )
    t_sample = 2400.0
    # Plume: column load from the burning area, carried toward the head direction (70 deg),
    # spreading laterally downwind; peak 1.5 g m-2 (vertical optical depth 6.75).
    ta = np.nan_to_num(arrival, nan=1e9)
    burning = (ta <= t_sample) & (t_sample < ta + residence)
    rows, cols = np.nonzero(burning)
    cx, cy = (cols.mean() - ix) * CELL, (iy - rows.mean()) * CELL
    s = (dx - cx) * np.sin(head) + (dy - cy) * np.cos(head)
    c = (dx - cx) * np.cos(head) - (dy - cy) * np.sin(head)
    width = 200.0 + 0.2 * np.maximum(s, 0.0)
    plume = np.exp(-0.5 * (c / width) ** 2) * np.exp(-np.maximum(-s, 0.0) / 250.0)
    plume *= np.exp(-np.maximum(s, 0.0) / 5000.0) * 200.0 / width
    smoke = (1.5e-3 * plume).astype(np.float32)
    x_ign = scene.x_min_m + (ix + 0.5) * CELL
    y_ign = scene.y_max_m - (iy + 0.5) * CELL
    return scene, smoke, (x_ign, y_ign)


def spawn(
    scene: RenderScene, t_s: float, distance_m: float, bearing_deg: float
) -> tuple[float, float, float]:
    """``(x, y, yaw)``: ``distance_m`` from the fire toward ``bearing_deg``, facing the fire."""
    ta = np.nan_to_num(scene.arrival_time_s, nan=1e9)
    rows, cols = np.nonzero((ta <= t_s) & (t_s < ta + scene.residence_time_s))
    x = scene.x_min_m + (cols + 0.5) * scene.cell_size_m
    y = scene.y_max_m - (rows + 0.5) * scene.cell_size_m
    ux, uy = np.sin(np.deg2rad(bearing_deg)), np.cos(np.deg2rad(bearing_deg))
    k = int(np.argmax(x * ux + y * uy))
    return (
        float(x[k] + distance_m * ux),
        float(y[k] + distance_m * uy),
        (bearing_deg + 180.0) % 360.0,
    )


def numpy_nadir(scene: RenderScene, cam: Camera, t_s: float) -> NDArray[np.uint8]:
    """Pure-numpy reference nadir renderer: fixed-point ray/terrain hit, hillshade, fire."""
    rays = cam.ray_directions()
    inv = 1.0 / scene.cell_size_m
    ny, nx = scene.shape

    def sample(
        a: NDArray[np.float32], x: NDArray[np.float64], y: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        fx = np.clip((x - scene.x_min_m) * inv - 0.5, 0, nx - 1.000001)
        fy = np.clip((scene.y_max_m - y) * inv - 0.5, 0, ny - 1.000001)
        j, i = fx.astype(np.int64), fy.astype(np.int64)
        wx, wy = fx - j, fy - i
        if a.ndim == 3:
            wx, wy = wx[..., None], wy[..., None]
        top = (1 - wx) * a[i, j] + wx * a[i, j + 1]
        bottom = (1 - wx) * a[i + 1, j] + wx * a[i + 1, j + 1]
        return np.asarray((1 - wy) * top + wy * bottom, dtype=np.float64)

    ground = np.full(rays.shape[:2], scene.elevation_at(cam.x_m, cam.y_m))
    for _ in range(6):
        t = (cam.z_m - ground) / -rays[..., 2]
        x, y = cam.x_m + t * rays[..., 0], cam.y_m + t * rays[..., 1]
        ground = sample(scene.elevation_m, x, y)
    n = sample(scene.normal, x, y)
    sun = np.asarray(DAY.sun_direction())
    lit = DAY.ambient + DAY.sun_intensity * np.clip((n @ sun) / np.linalg.norm(n, axis=-1), 0, 1)
    rgb = sample(scene.base_rgb, x, y) * lit[..., None]
    ta = sample(scene.arrival_filled_s, x, y)
    tr = sample(scene.residence_time_s, x, y)
    rgb[(ta <= t_s) & (t_s < ta + tr)] = (1.0, 0.6, 0.15)
    rgb[t_s >= ta + tr] = (0.08, 0.07, 0.07)
    return np.asarray(np.clip(rgb * 255 + 0.5, 0, 255), dtype=np.uint8)


def timed(fn: Callable[[], object], n: int) -> tuple[float, float]:
    """``(CPU, wall)`` seconds of this process per call of ``fn()`` over ``n`` calls.

    CPU time, not wall time: the benchmark machine is shared, and the process's own CPU time
    is what one dedicated core would spend (wall time is printed beside it for reference).
    """
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return cpu / n, wall / n


def save(img: NDArray[np.uint8], path: Path, scale: int = 4) -> None:
    """Write ``img`` as PNG, nearest-neighbour scaled."""
    h, w = img.shape[:2]
    Image.fromarray(img).resize((w * scale, h * scale), Image.Resampling.NEAREST).save(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path(".bench/render"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")

    t0 = time.perf_counter()
    scene, smoke, _ = synthetic_twin()
    print(f"scene {scene.shape} cells of {CELL:.0f} m built in {time.perf_counter() - t0:.2f} s")
    t_s = 2400.0
    # (distance from the fire m, bearing from the fire deg, height above ground m)
    cases = {"at front": (-15.0, 80.0, 120.0), "100 m away": (100.0, 170.0, 60.0)}
    cases["1 km away"] = (1000.0, 160.0, 120.0)
    poses = {}
    for name, (dist, bearing, agl) in cases.items():
        x, y, yaw = spawn(scene, t_s, dist, bearing)
        poses[name] = ((x, y, scene.elevation_at(x, y) + agl), yaw)

    t0 = time.perf_counter()
    render_pair(scene, *poses["at front"], t_s, smoke)
    print(f"first render_pair (JIT compile or cache load): {time.perf_counter() - t0:.2f} s")

    rng = np.random.default_rng(0)
    print(f"render_pair 64x64, {args.frames} calls each, yaw jittered:")
    for name, (pos, yaw) in poses.items():
        for label, sm in (("smoke", smoke), ("clear", None)):
            jitter = yaw + rng.normal(0, 20, args.frames)
            yaws = iter(np.concatenate([jitter, jitter]))  # the same poses for both timings

            def step(pos: Pose = pos, yaws: Iterator[float] = yaws, sm: Smoke = sm) -> None:
                render_pair(scene, pos, next(yaws), t_s, sm)

            sec, wall = timed(step, args.frames)
            set_num_threads(2)
            try:
                _, wall2 = timed(step, args.frames)
            finally:
                set_num_threads(1)
            print(
                f"  {name:11s} {label:5s}: {1 / sec:6.0f} pairs/s per CPU-second "
                f"({sec * 1e3:.2f} ms CPU, {wall * 1e3:.2f} ms wall); two threads "
                f"{wall2 * 1e3:.2f} ms wall (x{wall / wall2:.2f})"
            )

    cam = Camera(*poses["at front"][0], yaw_deg=poses["at front"][1])
    n_ref = max(args.frames // 3, 20)
    ref, _ = timed(lambda: numpy_nadir(scene, cam, t_s), n_ref)
    fast, _ = timed(lambda: render(scene, cam, t_s), args.frames)
    print(
        f"nadir view alone (CPU time): numba {1 / fast:.0f} frames/s, numpy reference"
        f" {1 / ref:.0f} frames/s,"
        f" ratio {ref / fast:.1f}x"
    )
    mask = render(scene, cam, t_s).fire_mask
    ref_mask = np.all(numpy_nadir(scene, cam, t_s) == np.array([255, 153, 38]), axis=-1)
    print(
        f"nadir fire mask vs the numpy reference: {mask.sum()} / {ref_mask.sum()} burning pixels,"
        f" agreement {np.mean(mask == ref_mask):.3f}"
    )

    for size, scale in ((64, 4), (256, 1)):
        for name, (pos, yaw) in poses.items():
            for light in (DAY, LOW_LIGHT):
                pair = render_pair(scene, pos, yaw, t_s, smoke, light, size=size)
                img = np.concatenate([pair.top.rgb, pair.angled.rgb], axis=1)
                tag = name.replace(" ", "_")
                save(img, args.out / f"{tag}_{light.name}_{size}.png", scale)
    print(f"sample frames written to {args.out}/")


if __name__ == "__main__":
    main()
