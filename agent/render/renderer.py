"""The UAV's sensors: a fast software camera over the served twin (replaces Unreal/AirSim).

Each pixel casts one ray from the camera into the twin's heightfield (bilinear in the
cell-centred ``elevation`` layer) and shades the point it hits:

* **terrain**: the fuel/canopy base colour (:func:`agent.render.palette.fuel_base_colours`) times
  Lambert hillshading, ``ambient (1 + n_z) / 2 + sun max(0, n . s)`` (normals exaggerated by
  ``hillshade_z_factor``, the cartographic z-factor), with a smooth sub-cell texture;
* **fire**: the fire state at the hit point follows :func:`twinbuilder.fire.burnout.fire_state_at`
  (burning while ``t_a <= t < t_a + T_r``), but ``arrival_time`` and ``residence_time`` are
  interpolated bilinearly at the hit point, so the front moves smoothly inside a cell. Burning
  points emit flame light (yellow at the front, orange then red behind it, flickering) that does
  not depend on the lighting; burned points are a dark scar with embers fading as
  ``exp(-(t - t_a - T_r) / max(T_r, 60 s))``;
* **smoke**: the column load ``M`` (kg m-2) of each cell is spread evenly over a plume layer from
  the ground to ``smoke_layer_top_m`` above it, so the extinction coefficient is
  ``k = Q_ext M / H``; the optical depth ``tau`` is integrated along the ray through the layer
  and the pixel becomes ``T c + (1 - T) c_smoke`` with ``T = exp(-tau)`` (Beer-Lambert, single
  scattering folded into the smoke colour; smoke in front of flames adds half the flame colour to
  its scattered light, so flames glow through it). ``Q_ext`` defaults to 4.5 m2 g-1: Reid et al.
  (2005, "A review of biomass burning emissions part III", Atmos. Chem. Phys. 5:827) give fresh
  smoke mass scattering efficiencies near 4 m2 g-1 at 550 nm with single-scattering albedos
  near 0.9, i.e. a mass extinction of about 4-5 m2 g-1. A 1 g m-2 column has a vertical optical
  depth of 4.5; spread over a 1 km layer, a few hundred metres of horizontal path through it is
  opaque, so a plume is visible from kilometres away in the angled view;
* **sky and haze**: rays that leave the grid or miss the terrain get a horizon-to-zenith
  gradient; every hit is blended toward the horizon colour with ``exp(-d / haze_distance_m)``.

Ray marching uses the terrain's Lipschitz bound ``L`` (max slope, per 8 x 8-cell block and its
neighbours): from a point ``dh`` above the ground the ray cannot reach the terrain before
``dh / (L |d_xy| - d_z)`` metres, so it takes that step (over-relaxed by 1.5, at most one block
sideways, at least half a cell and one pixel footprint), then refines the crossing by regula
falsi. A nadir ray needs about three steps, a 45-degree one about ten on average.
Inside the bounding box of the smoke the step is capped (3 cells, or three pixel footprints) so a
plume is not skipped; the optical depth is integrated exactly up to the hit point. The rays of
one image row are marched side by side, one step of each in turn (:func:`_march_rays`): every
ray takes the steps it would take alone, but the CPU overlaps the independent rays' chains of
dependent loads and divisions, where one ray at a time left it waiting on each step.

The kernels are numba-compiled (``cache=True``; fastmath without the no-NaN/no-inf flags); the
public functions are pure: the same inputs give the same image, bit for bit.

Threads: the pixel kernel releases the GIL, so with :func:`set_num_threads` (2) :func:`render_pair`
renders the odd rows of both views on a worker thread while the caller renders the even rows
(the two images are the ones one thread makes, bit for bit). The default is one thread: a
process that shares its cores with others (a Dask worker, an env process) gains nothing from a
second. ``set_num_threads(n, this_thread=True)`` sets it for the calling thread only (the
threads of :class:`agent.rl.vec.ThreadVecEnv`, which render several envs at once).
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from agent.errors import ConfigError
from agent.render.camera import Camera
from agent.render.palette import DAY, Lighting, fuel_base_colours

__all__ = [
    "DEFAULT_HILLSHADE_Z_FACTOR",
    "DEFAULT_MASS_EXTINCTION_M2_G",
    "DEFAULT_SMOKE_LAYER_TOP_M",
    "RenderResult",
    "RenderScene",
    "ViewPair",
    "get_num_threads",
    "render",
    "render_pair",
    "set_num_threads",
    "warm_up",
]

#: Mass extinction efficiency of fresh biomass-burning smoke at 550 nm, m2 g-1 (Reid et al.
#: 2005, part III: mass scattering near 4 m2 g-1, single-scattering albedo near 0.9).
DEFAULT_MASS_EXTINCTION_M2_G = 4.5
#: Top of the layer the smoke column is spread over, metres above ground.
DEFAULT_SMOKE_LAYER_TOP_M = 1000.0
#: Vertical exaggeration of the shading normals (cartographic hillshade z-factor).
DEFAULT_HILLSHADE_Z_FACTOR = 2.0

#: Arrival time written where the fire never arrives (the kernels run with fastmath, no NaN).
_NEVER_S = 1.0e20
#: Rays stop after this distance (m) whatever the grid size.
_MAX_RAY_M = 60_000.0
#: Cells whose vertical smoke optical depth is below this do not widen the smoke box.
_SMOKE_TAU_MIN = 3.0e-3
#: Longest ray step inside the smoke box, cells (the step also grows with the pixel footprint).
_SMOKE_STEP_CELLS = 3.0
#: Over-relaxation of the Lipschitz step (the crossing is then refined by regula falsi).
_RELAX = 1.5
#: Regula falsi iterations on the interval where the ray crosses the ground.
_REFINE = 1
#: Fraction of the flame colour added to the light scattered by smoke in front of flames.
_FLAME_SMOKE_GLOW = 0.5
#: Shortest ray step as a fraction of the pixel footprint at that range (cone marching).
_CONE = 1.0
#: Block size (cells) of the marcher's local Lipschitz bound.
_BLOCK = 8
#: Columns of the marcher's per-ray state (:func:`_march_rays`).
_STATE_SIZE = 10
_T, _T_PREV, _DH_PREV, _EXT_PREV, _FIRST, _T1, _TB0, _TB1, _HXY, _APPROACH = range(_STATE_SIZE)
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def _as_layer(
    name: str, value: ArrayLike | None, shape: tuple[int, ...], fill: float
) -> NDArray[np.float32]:
    """A ``(y, x)`` float32 C-contiguous copy of a layer (``fill`` where absent)."""
    if value is None:
        return np.full(shape, fill, dtype=np.float32)
    arr = np.ascontiguousarray(value, dtype=np.float32)
    if arr.shape != shape:
        raise ConfigError(
            f"render scene layer {name!r} has shape {arr.shape}, elevation has {shape}; "
            "every layer must be on the same (y, x) grid"
        )
    return arr


@dataclass(frozen=True, eq=False)
class RenderScene:
    """The static twin layers a camera renders, with what is precomputed from them.

    Build it once per episode (:meth:`from_layers`). Fire layers are static too: the fire state
    at any instant is derived from ``arrival_time_s`` and ``residence_time_s``.

    Attributes:
        elevation_m: ``(y, x)`` float32 terrain elevation, m above the vertical datum.
        x_min_m: West edge (cell corner) of the grid, m, twin CRS.
        y_max_m: North edge (cell corner) of the grid, m; row 0 is the northmost.
        cell_size_m: Cell size, m.
        fuel_model: ``(y, x)`` int16 FBFM40 codes.
        canopy_cover_pct: ``(y, x)`` float32 canopy cover, percent.
        canopy_height_m: ``(y, x)`` float32 canopy height, m.
        arrival_time_s: ``(y, x)`` float32 fire arrival, s since t0, NaN = never burns.
        residence_time_s: ``(y, x)`` float32 flaming residence time, s.
        smoke_layer_top_m: Height above ground of the top of the smoke layer, m.
        mass_extinction_m2_g: Smoke mass extinction efficiency ``Q_ext``, m2 g-1.
        hillshade_z_factor: Vertical exaggeration of the shading normals only (the
            cartographic z-factor; geometry is not exaggerated), so that gentle relief shows.
        base_rgb: ``(y, x, 3)`` float32 unlit terrain colour (derived).
        normal: ``(y, x, 3)`` float32 unit shading normal, east/north/up (derived).
        arrival_filled_s: ``arrival_time_s`` with NaN replaced by 1e20 s (derived).
        block_slope: ``(y / 8, x / 8)`` float32 Lipschitz bound (m m-1) of the bilinear
            heightfield around each 8 x 8-cell block, valid one block in every direction
            (derived; the marcher's local step bound).
        max_slope: Lipschitz bound of the whole bilinear heightfield, m m-1 (derived).
        max_elevation_m: Highest elevation, m (derived).
    """

    elevation_m: NDArray[np.float32]
    x_min_m: float
    y_max_m: float
    cell_size_m: float
    fuel_model: NDArray[np.int16]
    canopy_cover_pct: NDArray[np.float32]
    canopy_height_m: NDArray[np.float32]
    arrival_time_s: NDArray[np.float32]
    residence_time_s: NDArray[np.float32]
    smoke_layer_top_m: float = DEFAULT_SMOKE_LAYER_TOP_M
    mass_extinction_m2_g: float = DEFAULT_MASS_EXTINCTION_M2_G
    hillshade_z_factor: float = DEFAULT_HILLSHADE_Z_FACTOR
    base_rgb: NDArray[np.float32] = field(init=False, repr=False)
    normal: NDArray[np.float32] = field(init=False, repr=False)
    arrival_filled_s: NDArray[np.float32] = field(init=False, repr=False)
    block_slope: NDArray[np.float32] = field(init=False, repr=False)
    max_slope: float = field(init=False)
    max_elevation_m: float = field(init=False)
    _lit_cache: dict[Lighting, tuple[NDArray[np.float32], NDArray[np.float32]]] = field(
        init=False, repr=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        elev = np.ascontiguousarray(self.elevation_m, dtype=np.float32)
        if elev.ndim != 2 or min(elev.shape) < 2:
            raise ConfigError(f"render scene elevation must be (y, x) >= 2x2, got {elev.shape}")
        if not np.isfinite(elev).all():
            raise ConfigError("render scene elevation has NaN or infinite values; fill them first")
        if not self.cell_size_m > 0.0:
            raise ConfigError(f"render scene cell_size_m={self.cell_size_m} must be > 0")
        if not self.smoke_layer_top_m > 0.0:
            raise ConfigError(f"smoke_layer_top_m={self.smoke_layer_top_m} must be > 0")
        if not self.hillshade_z_factor > 0.0:
            raise ConfigError(f"hillshade_z_factor={self.hillshade_z_factor} must be > 0")
        if not self.mass_extinction_m2_g >= 0.0:
            raise ConfigError(f"mass_extinction_m2_g={self.mass_extinction_m2_g} must be >= 0")
        shape = elev.shape
        fuel = np.asarray(self.fuel_model)
        if fuel.shape != shape:
            raise ConfigError(f"render scene fuel_model has shape {fuel.shape}, not {shape}")
        cover = _as_layer("canopy_cover_pct", self.canopy_cover_pct, shape, 0.0)
        height = _as_layer("canopy_height_m", self.canopy_height_m, shape, 0.0)
        arrival = _as_layer("arrival_time_s", self.arrival_time_s, shape, np.nan)
        residence = _as_layer("residence_time_s", self.residence_time_s, shape, 1.0)
        residence = np.ascontiguousarray(np.maximum(np.nan_to_num(residence, nan=1.0), 1.0))
        set_ = functools.partial(object.__setattr__, self)
        set_("elevation_m", elev)
        set_("fuel_model", np.ascontiguousarray(fuel, dtype=np.int16))
        set_("canopy_cover_pct", cover)
        set_("canopy_height_m", height)
        set_("arrival_time_s", arrival)
        set_("residence_time_s", residence)
        set_("base_rgb", fuel_base_colours(fuel, cover, height))
        set_("normal", _normals(elev, self.cell_size_m, self.hillshade_z_factor))
        filled = np.where(np.isfinite(arrival), arrival, np.float32(_NEVER_S))
        set_("arrival_filled_s", np.ascontiguousarray(filled, dtype=np.float32))
        blocks = _block_slopes(elev, self.cell_size_m)
        set_("block_slope", blocks)
        set_("max_slope", float(blocks.max()))
        set_("max_elevation_m", float(elev.max()))

    @classmethod
    def from_layers(
        cls,
        *,
        elevation_m: ArrayLike,
        x_min_m: float,
        y_max_m: float,
        cell_size_m: float,
        fuel_model: ArrayLike,
        canopy_cover_pct: ArrayLike | None = None,
        canopy_height_m: ArrayLike | None = None,
        arrival_time_s: ArrayLike | None = None,
        residence_time_s: ArrayLike | None = None,
        smoke_layer_top_m: float = DEFAULT_SMOKE_LAYER_TOP_M,
        mass_extinction_m2_g: float = DEFAULT_MASS_EXTINCTION_M2_G,
        hillshade_z_factor: float = DEFAULT_HILLSHADE_Z_FACTOR,
    ) -> RenderScene:
        """Build a scene from twin static layers (as twinserver's ``/static`` serves them).

        ``x_min_m``/``y_max_m`` are the grid's outer corner: from cell-centre coordinates,
        ``x_min_m = x[0] - cell / 2`` and ``y_max_m = y[0] + cell / 2``. Missing canopy layers
        mean no canopy; missing fire layers mean nothing burns.

        Args:
            elevation_m: ``(y, x)`` elevation, m.
            x_min_m: West edge, m.
            y_max_m: North edge, m.
            cell_size_m: Cell size, m.
            fuel_model: ``(y, x)`` FBFM40 codes.
            canopy_cover_pct: ``(y, x)`` canopy cover, percent.
            canopy_height_m: ``(y, x)`` canopy height, m.
            arrival_time_s: ``(y, x)`` arrival time, s since t0, NaN = never burns.
            residence_time_s: ``(y, x)`` flaming residence time, s.
            smoke_layer_top_m: Top of the smoke layer above ground, m.
            mass_extinction_m2_g: Smoke mass extinction efficiency, m2 g-1.
            hillshade_z_factor: Vertical exaggeration of the shading normals.

        Returns:
            The scene, with hillshade normals and base colours precomputed.
        """
        elev = np.ascontiguousarray(elevation_m, dtype=np.float32)
        shape = elev.shape
        return cls(
            elevation_m=elev,
            x_min_m=float(x_min_m),
            y_max_m=float(y_max_m),
            cell_size_m=float(cell_size_m),
            fuel_model=np.asarray(fuel_model),
            canopy_cover_pct=_as_layer("canopy_cover_pct", canopy_cover_pct, shape, 0.0),
            canopy_height_m=_as_layer("canopy_height_m", canopy_height_m, shape, 0.0),
            arrival_time_s=_as_layer("arrival_time_s", arrival_time_s, shape, np.nan),
            residence_time_s=_as_layer("residence_time_s", residence_time_s, shape, 1.0),
            smoke_layer_top_m=float(smoke_layer_top_m),
            mass_extinction_m2_g=float(mass_extinction_m2_g),
            hillshade_z_factor=float(hillshade_z_factor),
        )

    @classmethod
    def from_twin_layers(
        cls,
        layers: Mapping[str, ArrayLike],
        x_m: ArrayLike,
        y_m: ArrayLike,
        **options: float,
    ) -> RenderScene:
        """Build a scene from twin variables named as in ``twin.nc`` and cell-centre coordinates.

        Args:
            layers: ``(y, x)`` arrays keyed by the twin variable names ``elevation``,
                ``fuel_model`` (required), ``canopy_cover``, ``canopy_height``,
                ``arrival_time``, ``residence_time`` (optional), as twinserver's ``/static``
                endpoint returns them.
            x_m: ``(x,)`` cell-centre x coordinates, ascending, m.
            y_m: ``(y,)`` cell-centre y coordinates, descending (north up), m.
            **options: ``smoke_layer_top_m``, ``mass_extinction_m2_g``, ``hillshade_z_factor``.

        Returns:
            The scene.

        Raises:
            ConfigError: A required layer is missing or the coordinates are not a regular
                north-up grid matching the layers.
        """
        for name in ("elevation", "fuel_model"):
            if name not in layers:
                raise ConfigError(
                    f"twin layers lack {name!r} (have {sorted(layers)}); request it from /static"
                )
        xs = np.asarray(x_m, dtype=np.float64)
        ys = np.asarray(y_m, dtype=np.float64)
        shape = np.shape(layers["elevation"])
        if xs.ndim != 1 or ys.ndim != 1 or (ys.size, xs.size) != shape or min(shape) < 2:
            raise ConfigError(
                f"coordinates x {xs.shape}, y {ys.shape} do not match the layers {shape}"
            )
        dx = np.diff(xs)
        dy = -np.diff(ys)
        cell = float(dx[0])
        regular = np.allclose(dx, cell, rtol=1e-6) and np.allclose(dy, cell, rtol=1e-6)
        if cell <= 0 or not regular:
            raise ConfigError(
                "coordinates are not a regular north-up grid with square cells "
                f"(x steps {dx.min()}..{dx.max()} m, y steps {-dy.max()}..{-dy.min()} m)"
            )
        return cls.from_layers(
            elevation_m=layers["elevation"],
            x_min_m=float(xs[0]) - cell / 2.0,
            y_max_m=float(ys[0]) + cell / 2.0,
            cell_size_m=cell,
            fuel_model=layers["fuel_model"],
            canopy_cover_pct=layers.get("canopy_cover"),
            canopy_height_m=layers.get("canopy_height"),
            arrival_time_s=layers.get("arrival_time"),
            residence_time_s=layers.get("residence_time"),
            **options,
        )

    def lit_layers(self, lighting: Lighting) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Per-cell lit terrain colour ``(y, x, 3)`` and illumination ``(y, x)`` for a lighting.

        Illumination is ``ambient * (1 + n_z) / 2 + sun * max(0, n . s)`` (Lambert, with sky
        light falling off on steep faces, half the sky hidden on a vertical one). Computed once
        per lighting and memoised on the scene (a few presets per episode at most).
        """
        cached = self._lit_cache.get(lighting)
        if cached is not None:
            return cached
        sun = np.asarray(lighting.sun_direction(), dtype=np.float64)
        n = self.normal.astype(np.float64)
        lam = np.clip(n @ sun, 0.0, None)
        lit = lighting.ambient * (0.5 + 0.5 * n[..., 2]) + lighting.sun_intensity * lam
        lit_rgb = np.ascontiguousarray(self.base_rgb * lit[..., None], dtype=np.float32)
        lit32 = np.ascontiguousarray(lit, dtype=np.float32)
        lit_rgb.setflags(write=False)
        lit32.setflags(write=False)
        result = (lit_rgb, lit32)
        if len(self._lit_cache) >= 4:
            self._lit_cache.clear()
        self._lit_cache[lighting] = result
        return result

    @property
    def shape(self) -> tuple[int, int]:
        """``(y, x)`` shape of every layer."""
        return (int(self.elevation_m.shape[0]), int(self.elevation_m.shape[1]))

    def elevation_at(self, x_m: float, y_m: float) -> float:
        """Bilinear terrain elevation (m) at a point, as the renderer sees it."""
        return float(
            _bilinear(
                self.elevation_m, x_m, y_m, self.x_min_m, self.y_max_m, 1.0 / self.cell_size_m
            )
        )


@dataclass(frozen=True, eq=False)
class RenderResult:
    """One rendered view.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 image.
        fire_mask: ``(H, W)`` bool ground truth: the pixel's ray hits a burning point
            (``fire_state == 1``), whatever smoke lies in front of it.
        fire_state: ``(H, W)`` int8 fire state at the hit point: 0 unburned, 1 burning,
            2 burned, -1 where the ray hits no terrain (sky or off the grid).
        smoke_optical_depth: ``(H, W)`` float32 smoke optical depth along the ray (1).
        depth_m: ``(H, W)`` float32 distance from the camera to the hit point, m (inf: no hit).
    """

    rgb: NDArray[np.uint8]
    fire_mask: NDArray[np.bool_]
    fire_state: NDArray[np.int8]
    smoke_optical_depth: NDArray[np.float32]
    depth_m: NDArray[np.float32]

    @property
    def fire_pixel_count(self) -> int:
        """Number of burning pixels."""
        return int(np.count_nonzero(self.fire_mask))


@dataclass(frozen=True, eq=False)
class ViewPair:
    """The two UAV views of one step.

    Attributes:
        top: Nadir view (image up = heading).
        angled: Forward view pitched down (45 degrees by default).
    """

    top: RenderResult
    angled: RenderResult


_threads = 1
_this_thread = threading.local()  # .threads: a calling thread's own setting
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def set_num_threads(n: int, *, this_thread: bool = False) -> None:
    """Render :func:`render_pair`'s two views on ``min(n, 2)`` threads.

    Args:
        n: Threads (1 or 2; more count as 2).
        this_thread: Set it for calls from the calling thread only (which then ignore the
            process's setting); otherwise for the whole process.

    Raises:
        ConfigError: For ``n < 1``.
    """
    global _threads
    if int(n) < 1:
        raise ConfigError(f"render threads must be >= 1, got {n}")
    if this_thread:
        _this_thread.threads = min(int(n), 2)
    else:
        _threads = min(int(n), 2)


def get_num_threads() -> int:
    """Threads :func:`render_pair` uses when called from this thread (1 or 2)."""
    return int(getattr(_this_thread, "threads", _threads))


def _worker() -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="firetwin-render")
        return _pool


def render(
    scene: RenderScene,
    camera: Camera,
    t_s: float,
    smoke_kg_m2: ArrayLike | None = None,
    lighting: Lighting = DAY,
) -> RenderResult:
    """Render one camera view of the twin at time ``t_s``.

    Args:
        scene: Static layers (:meth:`RenderScene.from_layers`).
        camera: Camera pose and image size.
        t_s: Simulation time, s since t0.
        smoke_kg_m2: ``(y, x)`` float32 smoke column load at ``t_s``, kg m-2, on the scene grid;
            ``None`` for clear air.
        lighting: Lighting preset (:data:`agent.render.palette.DAY`,
        :data:`agent.render.palette.LOW_LIGHT`).

    Returns:
        The image and its per-pixel ground truth.
    """
    smoke, box = _prepare_smoke(scene, smoke_kg_m2)
    job = _view_job(scene, camera, _checked_time(t_s), smoke, box, lighting)
    _render_rows((job,), 0, 1)
    return _result(job.frame)


def render_pair(
    scene: RenderScene,
    position_m: ArrayLike,
    yaw_deg: float,
    t_s: float,
    smoke_kg_m2: ArrayLike | None = None,
    lighting: Lighting = DAY,
    *,
    size: int = 64,
    fov_deg: float = 90.0,
    angled_pitch_deg: float = -45.0,
) -> ViewPair:
    """Render the nadir and the angled view from one UAV pose (what the env does each step).

    Args:
        scene: Static layers.
        position_m: ``(x, y, z)`` of the UAV (any 3-sequence), m, twin CRS; ``z`` above the
            vertical datum.
        yaw_deg: Heading, degrees clockwise from north (both cameras face it).
        t_s: Simulation time, s since t0.
        smoke_kg_m2: ``(y, x)`` smoke column load at ``t_s``, kg m-2, or ``None``.
        lighting: Lighting preset.
        size: Width and height of both images, pixels.
        fov_deg: Horizontal field of view of both cameras, degrees.
        angled_pitch_deg: Pitch of the angled camera, degrees (negative = down).

    Returns:
        ``ViewPair(top, angled)``.
    """
    pos = np.asarray(position_m, dtype=np.float64)
    if pos.shape != (3,):
        raise ConfigError(f"render_pair position_m must be (x, y, z), got shape {pos.shape}")
    x, y, z = float(pos[0]), float(pos[1]), float(pos[2])
    top_cam = Camera(x, y, z, yaw_deg, -90.0, fov_deg, size, size)
    angled_cam = Camera(x, y, z, yaw_deg, angled_pitch_deg, fov_deg, size, size)
    smoke, box = _prepare_smoke(scene, smoke_kg_m2)
    t = _checked_time(t_s)
    jobs = tuple(_view_job(scene, c, t, smoke, box, lighting) for c in (top_cam, angled_cam))
    if get_num_threads() > 1:  # odd rows of both views on the worker, even ones here
        odd = _worker().submit(_render_rows, jobs, 1, 2)
        _render_rows(jobs, 0, 2)
        odd.result()
    else:
        _render_rows(jobs, 0, 1)
    return ViewPair(top=_result(jobs[0].frame), angled=_result(jobs[1].frame))


def warm_up() -> float:
    """Compile (or load from the numba cache) the render kernels; returns the seconds taken."""
    start = time.perf_counter()
    n = 8
    elev = np.zeros((n, n), dtype=np.float32)
    scene = RenderScene.from_layers(
        elevation_m=elev,
        x_min_m=0.0,
        y_max_m=n * 30.0,
        cell_size_m=30.0,
        fuel_model=np.full((n, n), 102, dtype=np.int16),
        arrival_time_s=np.zeros((n, n), dtype=np.float32),
        residence_time_s=np.full((n, n), 60.0, dtype=np.float32),
    )
    smoke = np.full((n, n), 1.0e-3, dtype=np.float32)
    render_pair(scene, (120.0, 120.0, 100.0), 0.0, 10.0, smoke, size=4)
    return time.perf_counter() - start


# --------------------------------------------------------------------------------------------
# Python-side preparation


def _block_slopes(elev: NDArray[np.float32], cell_size_m: float) -> NDArray[np.float32]:
    """Lipschitz bound of the bilinear heightfield per block, dilated by one block.

    The bilinear patch between cell centres ``(i, j)`` and ``(i + 1, j + 1)`` has a gradient
    bounded by ``max(|dz_x|) + max(|dz_y|)`` over its four edges (per metre). The bound of a
    block is the maximum over its :data:`_BLOCK` x :data:`_BLOCK` patches and those of the eight
    neighbouring blocks, so it holds along any ray step that moves at most one block
    horizontally. Clipped to ``[0.02, 4]``.
    """
    e = elev.astype(np.float64)
    ny, nx = e.shape
    ddx = np.abs(np.diff(e, axis=1)) / cell_size_m  # (ny, nx - 1)
    ddy = np.abs(np.diff(e, axis=0)) / cell_size_m  # (ny - 1, nx)
    patch = np.maximum(ddx[:-1], ddx[1:]) + np.maximum(ddy[:, :-1], ddy[:, 1:])
    nby, nbx = -(-(ny - 1) // _BLOCK), -(-(nx - 1) // _BLOCK)
    padded = np.zeros((nby * _BLOCK, nbx * _BLOCK))
    padded[: ny - 1, : nx - 1] = patch
    blocks = padded.reshape(nby, _BLOCK, nbx, _BLOCK).max(axis=(1, 3))
    halo = np.pad(blocks, 1, mode="edge")
    dilated = np.max(
        [halo[di : di + nby, dj : dj + nbx] for di in range(3) for dj in range(3)], axis=0
    )
    return np.ascontiguousarray(np.clip(dilated, 0.02, 4.0), dtype=np.float32)


def _normals(elev: NDArray[np.float32], cell_size_m: float, z_factor: float) -> NDArray[np.float32]:
    """Unit shading normals ``(y, x, 3)`` (east, north, up), central differences."""
    e = elev.astype(np.float64) * z_factor
    dz_drow, dz_dcol = np.gradient(e, cell_size_m)
    dz_dx = dz_dcol
    dz_dy = -dz_drow  # rows run south
    n = np.stack([-dz_dx, -dz_dy, np.ones_like(e)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.ascontiguousarray(n, dtype=np.float32)


def _checked_time(t_s: float) -> float:
    t = float(t_s)
    if not math.isfinite(t):
        raise ConfigError(f"render time t_s={t_s} must be finite (seconds since t0)")
    return t


def _prepare_smoke(
    scene: RenderScene, smoke_kg_m2: ArrayLike | None
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Validated smoke array and the bounding box ``(r0, r1, c0, c1)`` of its thick part."""
    shape = scene.shape
    if smoke_kg_m2 is None:
        return np.zeros((1, 1), dtype=np.float32), np.array([-1, -1, -1, -1], dtype=np.int64)
    smoke = np.ascontiguousarray(smoke_kg_m2, dtype=np.float32)
    if smoke.shape != shape:
        raise ConfigError(
            f"smoke column load has shape {smoke.shape}, the render scene grid is {shape}; "
            "fetch smoke on the scene grid (same bbox and stride)"
        )
    q_per_kg = scene.mass_extinction_m2_g * 1000.0
    box = np.empty(4, dtype=np.int64)
    if not _smoke_box(smoke, _SMOKE_TAU_MIN / max(q_per_kg, 1e-30), box):
        smoke = np.ascontiguousarray(np.clip(np.nan_to_num(smoke, nan=0.0), 0.0, 1.0e3))
        _smoke_box(smoke, _SMOKE_TAU_MIN / max(q_per_kg, 1e-30), box)
    return smoke, box


class _Geometry(NamedTuple):
    """The scene geometry the ray marcher reads (metres, twin CRS; one typed bundle).

    Attributes:
        x_min_m: West edge of the grid.
        y_max_m: North edge.
        x_max_m: East edge.
        y_min_m: South edge.
        cell_size_m: Cell size.
        max_slope: Lipschitz bound of the whole heightfield, m m-1.
        max_elevation_m: Highest terrain point.
        smoke_layer_top_m: Top of the smoke layer above the ground.
        extinction_per_load: Smoke extinction coefficient per column load, m-1 per kg m-2.
        smoke_box: ``(r0, r1, c0, c1)`` cells of the thick smoke, ``-1`` everywhere when none.
    """

    x_min_m: float
    y_max_m: float
    x_max_m: float
    y_min_m: float
    cell_size_m: float
    max_slope: float
    max_elevation_m: float
    smoke_layer_top_m: float
    extinction_per_load: float
    smoke_box: tuple[int, int, int, int]


class _Layers(NamedTuple):
    """The ``(y, x)`` arrays the kernels read.

    Attributes:
        elevation_m: Terrain, m.
        block_slope: Per-block Lipschitz bound, m m-1 (:func:`_block_slopes`).
        lit_rgb: Lit terrain colour ``(y, x, 3)``.
        lit: Illumination.
        arrival_s: Fire arrival, s since t0, 1e20 where it never burns.
        residence_s: Flaming residence, s.
        smoke_kg_m2: Smoke column load, kg m-2 (``(1, 1)`` zeros for clear air).
    """

    elevation_m: NDArray[np.float32]
    block_slope: NDArray[np.float32]
    lit_rgb: NDArray[np.float32]
    lit: NDArray[np.float32]
    arrival_s: NDArray[np.float32]
    residence_s: NDArray[np.float32]
    smoke_kg_m2: NDArray[np.float32]


class _Pinhole(NamedTuple):
    """A camera as the kernel reads it (world axes east, north, up).

    Attributes:
        origin_m: Optical centre ``(x, y, z)``, m.
        forward: Unit optical axis.
        right: Unit image +column direction.
        up: Unit image -row direction.
        tan_half_x: ``tan(hfov / 2)``.
        tan_half_y: ``tan(vfov / 2)``.
        pixel_per_m: Pixel footprint per metre of range at the image centre.
    """

    origin_m: tuple[float, float, float]
    forward: tuple[float, float, float]
    right: tuple[float, float, float]
    up: tuple[float, float, float]
    tan_half_x: float
    tan_half_y: float
    pixel_per_m: float


class _Sky(NamedTuple):
    """What the kernel needs of a :class:`~agent.render.palette.Lighting`.

    The terrain is lit beforehand (:meth:`RenderScene.lit_layers`).

    Attributes:
        zenith_rgb: Sky colour straight up, 0..1.
        horizon_rgb: Sky and haze colour at the horizon.
        smoke_rgb: Colour of the light smoke scatters.
        haze_distance_m: E-folding distance of the haze, m.
        flame_gain: Brightness of the flames' emitted light.
    """

    zenith_rgb: tuple[float, float, float]
    horizon_rgb: tuple[float, float, float]
    smoke_rgb: tuple[float, float, float]
    haze_distance_m: float
    flame_gain: float


class _Frame(NamedTuple):
    """The kernel's outputs, ``(H, W)`` per pixel (see :class:`RenderResult`).

    Attributes:
        rgb: ``(H, W, 3)`` uint8 colour.
        fire_state: int8 fire state at the hit point, -1 without a hit.
        tau: float32 smoke optical depth along the ray.
        depth_m: float32 range to the hit point, -1 without a hit.
    """

    rgb: NDArray[np.uint8]
    fire_state: NDArray[np.int8]
    tau: NDArray[np.float32]
    depth_m: NDArray[np.float32]


def _vec3(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@functools.lru_cache(maxsize=32)
def _sky(lighting: Lighting) -> _Sky:
    return _Sky(
        zenith_rgb=_vec3(np.asarray(lighting.sky_zenith_rgb, dtype=np.float64)),
        horizon_rgb=_vec3(np.asarray(lighting.sky_horizon_rgb, dtype=np.float64)),
        smoke_rgb=_vec3(np.asarray(lighting.smoke_rgb, dtype=np.float64)),
        haze_distance_m=float(lighting.haze_distance_m),
        flame_gain=float(lighting.flame_gain),
    )


class _ViewJob(NamedTuple):
    """One view's kernel arguments and its output frame (filled by :func:`_render_rows`)."""

    layers: _Layers
    geo: _Geometry
    cam: _Pinhole
    sky: _Sky
    t_s: float
    frame: _Frame


def _view_job(
    scene: RenderScene,
    camera: Camera,
    t_s: float,
    smoke: NDArray[np.float32],
    box: NDArray[np.int64],
    lighting: Lighting,
) -> _ViewJob:
    ny, nx = scene.shape
    geo = _Geometry(
        x_min_m=scene.x_min_m,
        y_max_m=scene.y_max_m,
        x_max_m=scene.x_min_m + nx * scene.cell_size_m,
        y_min_m=scene.y_max_m - ny * scene.cell_size_m,
        cell_size_m=scene.cell_size_m,
        max_slope=scene.max_slope,
        max_elevation_m=scene.max_elevation_m,
        smoke_layer_top_m=scene.smoke_layer_top_m,
        extinction_per_load=scene.mass_extinction_m2_g * 1000.0 / scene.smoke_layer_top_m,
        smoke_box=(int(box[0]), int(box[1]), int(box[2]), int(box[3])),
    )
    tx, ty = camera.tan_half_fov()
    forward, right, up = camera.basis()
    cam = _Pinhole(
        origin_m=(float(camera.x_m), float(camera.y_m), float(camera.z_m)),
        forward=_vec3(forward),
        right=_vec3(right),
        up=_vec3(up),
        tan_half_x=tx,
        tan_half_y=ty,
        pixel_per_m=2.0 * tx / camera.width,
    )
    h, w = camera.height, camera.width
    frame = _Frame(
        rgb=np.empty((h, w, 3), dtype=np.uint8),
        fire_state=np.empty((h, w), dtype=np.int8),
        tau=np.empty((h, w), dtype=np.float32),
        depth_m=np.empty((h, w), dtype=np.float32),
    )
    lit_rgb, lit = scene.lit_layers(lighting)
    layers = _Layers(
        elevation_m=scene.elevation_m,
        block_slope=scene.block_slope,
        lit_rgb=lit_rgb,
        lit=lit,
        arrival_s=scene.arrival_filled_s,
        residence_s=scene.residence_time_s,
        smoke_kg_m2=smoke,
    )
    return _ViewJob(layers, geo, cam, _sky(lighting), t_s, frame)


def _render_rows(jobs: tuple[_ViewJob, ...], row0: int, row_step: int) -> None:
    """Render rows ``row0, row0 + row_step, ...`` of every job's view (releases the GIL)."""
    for job in jobs:
        _render_kernel(job.layers, job.geo, job.cam, job.sky, job.t_s, job.frame, row0, row_step)


def _result(frame: _Frame) -> RenderResult:
    depth = frame.depth_m
    depth[depth < 0.0] = np.inf
    state = frame.fire_state
    return RenderResult(
        rgb=frame.rgb,
        fire_mask=state == 1,
        fire_state=state,
        smoke_optical_depth=frame.tau,
        depth_m=depth,
    )


# --------------------------------------------------------------------------------------------
# Kernels


@njit(cache=True)
def _smoke_box(smoke: NDArray[np.float32], threshold: float, box: NDArray[np.int64]) -> bool:
    """Bounding box of cells with load >= threshold into ``box``; False on NaN or negatives."""
    ny, nx = smoke.shape
    r0, r1, c0, c1 = ny, -1, nx, -1
    for i in range(ny):
        for j in range(nx):
            v = smoke[i, j]
            if not v >= 0.0:  # NaN or negative
                return False
            if v >= threshold:
                r0 = min(r0, i)
                r1 = max(r1, i)
                c0 = min(c0, j)
                c1 = max(c1, j)
    if r1 < 0:
        box[:] = -1
    else:
        box[0], box[1], box[2], box[3] = r0, r1, c0, c1
    return True


@njit(cache=True, fastmath=_FASTMATH)
def _bilinear(
    a: NDArray[np.float32], x: float, y: float, x_min: float, y_max: float, inv_cell: float
) -> float:
    ny, nx = a.shape
    fx = min(max((x - x_min) * inv_cell - 0.5, 0.0), nx - 1.000001)
    fy = min(max((y_max - y) * inv_cell - 0.5, 0.0), ny - 1.000001)
    j = int(fx)
    i = int(fy)
    wx = fx - j
    wy = fy - i
    top = (1.0 - wx) * a[i, j] + wx * a[i, j + 1]
    bottom = (1.0 - wx) * a[i + 1, j] + wx * a[i + 1, j + 1]
    return float((1.0 - wy) * top + wy * bottom)


@njit(cache=True, fastmath=_FASTMATH)
def _cell_weights(
    gx: float, gy: float, ny: int, nx: int
) -> tuple[int, int, float, float, float, float]:
    """Cell ``(i, j)`` and the bilinear weights of its four corners at grid point ``(gx, gy)``.

    ``gx, gy`` are in cell units from the first cell centre (clamped to the grid), the weights
    those of ``[i, j], [i, j + 1], [i + 1, j], [i + 1, j + 1]``.
    """
    fx = min(max(gx, 0.0), nx - 1.000001)
    fy = min(max(gy, 0.0), ny - 1.000001)
    j = int(fx)
    i = int(fy)
    wx = fx - j
    wy = fy - i
    return i, j, (1.0 - wy) * (1.0 - wx), (1.0 - wy) * wx, wy * (1.0 - wx), wy * wx


@njit(cache=True, fastmath=_FASTMATH)
def _hash01(i: int, j: int, k: int) -> float:
    """Deterministic hash of three integers to ``[0, 1)``."""
    h = (i * 374761393 + j * 668265263 + k * 1442695041) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return h / 4294967296.0


@njit(cache=True, fastmath=_FASTMATH)
def _value_noise(u: float, v: float, k: int) -> float:
    """Smooth value noise in ``[0, 1)``: hashes on the integer lattice, bilinear between."""
    fu = math.floor(u)
    fv = math.floor(v)
    iu = int(fu) + 16
    iv = int(fv) + 16
    wu = u - fu
    wv = v - fv
    wu = wu * wu * (3.0 - 2.0 * wu)
    wv = wv * wv * (3.0 - 2.0 * wv)
    top = (1.0 - wu) * _hash01(iv, iu, k) + wu * _hash01(iv, iu + 1, k)
    bottom = (1.0 - wu) * _hash01(iv + 1, iu, k) + wu * _hash01(iv + 1, iu + 1, k)
    return (1.0 - wv) * top + wv * bottom


@njit(cache=True, fastmath=_FASTMATH)
def _slab(o: float, d: float, lo: float, hi: float, t0: float, t1: float) -> tuple[float, float]:
    """Clip the ray interval ``[t0, t1]`` to ``lo <= o + t d <= hi``."""
    if abs(d) < 1e-12:
        if o < lo or o > hi:
            return 1.0, 0.0
        return t0, t1
    ta = (lo - o) / d
    tb = (hi - o) / d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(cache=True, fastmath=_FASTMATH)
def _march_rays(
    elev: NDArray[np.float32],
    block_slope: NDArray[np.float32],
    smoke: NDArray[np.float32],
    geo: _Geometry,
    origin: tuple[float, float, float],
    rays: NDArray[np.float64],
    pix: float,
    state: NDArray[np.float64],
    active: NDArray[np.int64],
    tau_out: NDArray[np.float64],
    t_hit_out: NDArray[np.float64],
) -> None:
    """March unit rays through the heightfield and the smoke layer (module docstring).

    The rays ``rays[k] = (dx, dy, dz)`` (one image row) are marched side by side: one step
    of every ray still marching, then the next step of each. Every ray takes the steps it
    would take alone, so the results do not depend on its neighbours; the rays' independent
    dependency chains keep the CPU busy where one ray at a time would wait on each step.

    Args:
        elev: Terrain, m (:class:`_Layers`).
        block_slope: Per-block Lipschitz bound of the terrain.
        smoke: Smoke column load, kg m-2.
        geo: The scene geometry.
        origin: The rays' common origin, m.
        rays: ``(n, 3)`` unit directions.
        pix: Pixel footprint per metre of range.
        state: ``(n, _STATE_SIZE)`` scratch space.
        active: ``(n,)`` scratch space.
        tau_out: Smoke optical depth up to the hit (or the ray's end), per ray.
        t_hit_out: Range of the hit, m, per ray; -1 where the ray meets no terrain.
    """
    ny, nx = elev.shape
    x_min, y_max, cell = geo.x_min_m, geo.y_max_m, geo.cell_size_m
    lip, z_top, layer_top = geo.max_slope, geo.max_elevation_m, geo.smoke_layer_top_m
    k_per_load = geo.extinction_per_load
    inv_cell = 1.0 / cell
    ox, oy, oz = origin
    r0, r1, c0, c1 = geo.smoke_box
    has_smoke = r0 >= 0
    n_active = 0
    for k in range(rays.shape[0]):
        dx, dy, dz = rays[k, 0], rays[k, 1], rays[k, 2]
        hxy = math.sqrt(dx * dx + dy * dy)
        t0, t1 = _slab(ox, dx, x_min, geo.x_max_m, 0.0, _MAX_RAY_M)
        t0, t1 = _slab(oy, dy, geo.y_min_m, y_max, t0, t1)
        tb0, tb1 = 1.0, 0.0
        if has_smoke:
            # Smoke box in metres (cell edges), widened by one cell for the bilinear footprint.
            tb0, tb1 = _slab(
                ox, dx, x_min + (c0 - 1) * cell, x_min + (c1 + 2) * cell, 0.0, _MAX_RAY_M
            )
            tb0, tb1 = _slab(oy, dy, y_max - (r1 + 2) * cell, y_max - (r0 - 1) * cell, tb0, tb1)
        tau_out[k] = 0.0
        t_hit_out[k] = -1.0
        if t0 > t1:
            continue
        state[k, _T] = t0
        state[k, _T_PREV] = t0
        state[k, _DH_PREV] = 1.0
        state[k, _EXT_PREV] = 0.0  # smoke extinction (m-1) at t_prev, held over [t_prev, t]
        state[k, _FIRST] = 1.0
        state[k, _T1] = t1
        state[k, _TB0] = tb0
        state[k, _TB1] = tb1
        state[k, _HXY] = hxy
        state[k, _APPROACH] = lip * hxy - dz  # max closing speed toward the ground per metre
        active[n_active] = k
        n_active += 1
    while n_active > 0:
        still = 0
        for a in range(n_active):
            k = active[a]
            dx, dy, dz = rays[k, 0], rays[k, 1], rays[k, 2]
            t = state[k, _T]
            t_prev = state[k, _T_PREV]
            dh_prev = state[k, _DH_PREV]
            ext_prev = state[k, _EXT_PREV]
            first = state[k, _FIRST] > 0.5
            t1 = state[k, _T1]
            tau = tau_out[k]
            done = False
            last = t >= t1
            if last:
                t = t1
            z = oz + t * dz
            if z > z_top + layer_top:  # above terrain and smoke
                tau += ext_prev * (t - t_prev)
                ext_prev = 0.0
                if dz >= 0.0 or last:
                    done = True
                else:
                    t_prev = t
                    dh_prev = z - z_top
                    t += (z - z_top - layer_top) / -dz + 1e-3
                    first = False
            else:
                px = ox + t * dx
                py = oy + t * dy
                i, j, w00, w01, w10, w11 = _cell_weights(
                    (px - x_min) * inv_cell - 0.5, (y_max - py) * inv_cell - 0.5, ny, nx
                )
                hgt = (
                    w00 * elev[i, j]
                    + w01 * elev[i, j + 1]
                    + w10 * elev[i + 1, j]
                    + w11 * elev[i + 1, j + 1]
                )
                dh = z - hgt
                if dh <= 0.0:
                    if first:
                        t_hit = t
                    else:  # regula falsi on [t_prev, t], where dh goes from + to -
                        lo, hi = t_prev, t
                        dlo, dhi = dh_prev, dh
                        for _ in range(_REFINE):
                            tm = lo + (hi - lo) * dlo / (dlo - dhi)
                            hm = _bilinear(elev, ox + tm * dx, oy + tm * dy, x_min, y_max, inv_cell)
                            dm = oz + tm * dz - hm
                            if dm > 0.0:
                                lo, dlo = tm, dm
                            else:
                                hi, dhi = tm, dm
                        t_hit = lo + (hi - lo) * dlo / (dlo - dhi)
                    tau += ext_prev * (t_hit - t_prev)
                    t_hit_out[k] = t_hit
                    done = True
                else:
                    tau += ext_prev * (t - t_prev)
                    tb0, tb1 = state[k, _TB0], state[k, _TB1]
                    hxy = state[k, _HXY]
                    terrain_possible = state[k, _APPROACH] > 1e-9 and not (z > z_top and dz >= 0.0)
                    if last or (not terrain_possible and not (has_smoke and t < tb1)):
                        done = True  # nothing more to meet on this ray
                    else:
                        step = 1e9
                        if terrain_possible:
                            # Local bound, valid while the ray moves at most one block sideways.
                            lip_loc = block_slope[i // _BLOCK, j // _BLOCK]
                            near = lip_loc * hxy - dz
                            if near > 1e-9:
                                step = _RELAX * dh / near
                            if hxy > 1e-6:
                                step = min(step, _BLOCK * cell / hxy)
                        step = max(step, 0.5 * cell, _CONE * pix * t)
                        ext_prev = 0.0
                        if has_smoke:
                            if tb0 <= t <= tb1:
                                step = min(step, max(_SMOKE_STEP_CELLS * cell, 3.0 * pix * t))
                                if dh < layer_top:
                                    load = (
                                        w00 * smoke[i, j]
                                        + w01 * smoke[i, j + 1]
                                        + w10 * smoke[i + 1, j]
                                        + w11 * smoke[i + 1, j + 1]
                                    )
                                    ext_prev = k_per_load * load
                            elif t < tb0:
                                step = min(step, tb0 - t + 1e-3)
                        t_prev = t
                        dh_prev = dh
                        t += step
                        first = False
            tau_out[k] = tau
            if not done:
                state[k, _T] = t
                state[k, _T_PREV] = t_prev
                state[k, _DH_PREV] = dh_prev
                state[k, _EXT_PREV] = ext_prev
                state[k, _FIRST] = 1.0 if first else 0.0
                active[still] = k
                still += 1
        n_active = still


@njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _render_kernel(
    layers: _Layers,
    geo: _Geometry,
    cam: _Pinhole,
    sky: _Sky,
    t_s: float,
    out: _Frame,
    row0: int,
    row_step: int,
) -> None:
    """Render rows ``row0::row_step`` of ``cam`` at time ``t_s`` into ``out``."""
    inv_cell = 1.0 / geo.cell_size_m
    fwd, right, up = cam.forward, cam.right, cam.up
    elev, block_slope, lit_rgb, lit, arrival, residence, smoke = layers
    rgb_out, state_out, tau_out, depth_out = out
    h_img, w_img = state_out.shape
    frame = math.floor(t_s * 2.0)  # flame flicker changes twice a second
    col = np.empty(3, dtype=np.float64)
    smoke_col = np.empty(3, dtype=np.float64)
    rays = np.empty((w_img, 3), dtype=np.float64)
    ray_state = np.empty((w_img, _STATE_SIZE), dtype=np.float64)
    active = np.empty(w_img, dtype=np.int64)
    taus = np.empty(w_img, dtype=np.float64)
    t_hits = np.empty(w_img, dtype=np.float64)
    for row in range(row0, h_img, row_step):
        sy = (1.0 - (row + 0.5) / h_img * 2.0) * cam.tan_half_y
        for c in range(w_img):
            sx = ((c + 0.5) / w_img * 2.0 - 1.0) * cam.tan_half_x
            dx = fwd[0] + sx * right[0] + sy * up[0]
            dy = fwd[1] + sx * right[1] + sy * up[1]
            dz = fwd[2] + sx * right[2] + sy * up[2]
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            rays[c, 0] = dx / norm
            rays[c, 1] = dy / norm
            rays[c, 2] = dz / norm
        _march_rays(
            elev,
            block_slope,
            smoke,
            geo,
            cam.origin_m,
            rays,
            cam.pixel_per_m,
            ray_state,
            active,
            taus,
            t_hits,
        )
        for c in range(w_img):
            dx, dy, dz = rays[c, 0], rays[c, 1], rays[c, 2]
            tau = taus[c]
            t_hit = t_hits[c]
            tau_out[row, c] = tau
            if t_hit >= 0.0:
                state = _shade_hit(
                    cam.origin_m[0] + t_hit * dx,
                    cam.origin_m[1] + t_hit * dy,
                    lit_rgb,
                    lit,
                    arrival,
                    residence,
                    geo.x_min_m,
                    geo.y_max_m,
                    inv_cell,
                    t_s,
                    frame,
                    sky.flame_gain,
                    col,
                )
                state_out[row, c] = state
                # Smoke in front of flames is lit by them: its in-scattered light turns orange.
                glow = _FLAME_SMOKE_GLOW if state == 1 else 0.0
                for k in range(3):
                    smoke_col[k] = sky.smoke_rgb[k] + glow * col[k]
                haze = math.exp(-t_hit / sky.haze_distance_m)
                for k in range(3):
                    col[k] = col[k] * haze + sky.horizon_rgb[k] * (1.0 - haze)
                depth_out[row, c] = t_hit
            else:
                state_out[row, c] = -1
                depth_out[row, c] = -1.0
                s = min(max(dz, 0.0) * 1.4, 1.0) ** 0.6
                for k in range(3):
                    col[k] = sky.horizon_rgb[k] + (sky.zenith_rgb[k] - sky.horizon_rgb[k]) * s
                    smoke_col[k] = sky.smoke_rgb[k]
            trans = math.exp(-tau)
            for k in range(3):
                v = col[k] * trans + smoke_col[k] * (1.0 - trans)
                rgb_out[row, c, k] = np.uint8(min(max(v * 255.0 + 0.5, 0.0), 255.0))


@njit(cache=True, fastmath=_FASTMATH)
def _shade_hit(
    px: float,
    py: float,
    lit_rgb: NDArray[np.float32],
    lit: NDArray[np.float32],
    arrival: NDArray[np.float32],
    residence: NDArray[np.float32],
    x_min: float,
    y_max: float,
    inv_cell: float,
    t_s: float,
    frame: int,
    flame_gain: float,
    col: NDArray[np.float64],
) -> int:
    """Colour of the terrain point ``(px, py)`` into ``col``; returns its fire state."""
    ny, nx = arrival.shape
    gx = (px - x_min) * inv_cell - 0.5
    gy = (y_max - py) * inv_cell - 0.5
    i, j, w00, w01, w10, w11 = _cell_weights(gx, gy, ny, nx)
    # Sub-cell texture: smooth noise on a quarter-cell lattice, +-8 %.
    tex = 0.92 + 0.16 * _value_noise(gx * 4.0, gy * 4.0, 0)
    for k in range(3):
        col[k] = (
            w00 * lit_rgb[i, j, k]
            + w01 * lit_rgb[i, j + 1, k]
            + w10 * lit_rgb[i + 1, j, k]
            + w11 * lit_rgb[i + 1, j + 1, k]
        ) * tex
    ta = w00 * arrival[i, j] + w01 * arrival[i, j + 1]
    ta += w10 * arrival[i + 1, j] + w11 * arrival[i + 1, j + 1]
    if t_s < ta:
        return 0
    tr = w00 * residence[i, j] + w01 * residence[i, j + 1]
    tr += w10 * residence[i + 1, j] + w11 * residence[i + 1, j + 1]
    age = t_s - ta
    if age < tr:  # flaming: emitted light, independent of the illumination
        a = age / tr
        if a < 0.25:  # yellow at the front, then orange, then dull red as it dies down
            u = a / 0.25
            r, g, b = 1.0, 0.86 - 0.34 * u, 0.32 - 0.24 * u
        else:
            u = (a - 0.25) / 0.75
            r, g, b = 1.0 - 0.25 * u, 0.52 - 0.34 * u, 0.08 - 0.05 * u
        flicker = 0.8 + 0.4 * _value_noise(gx * 2.0, gy * 2.0, frame)
        gain = flame_gain * (1.0 - 0.35 * a) * flicker
        col[0] = r * gain
        col[1] = g * gain
        col[2] = b * gain
        return 1
    since = age - tr
    light = w00 * lit[i, j] + w01 * lit[i, j + 1] + w10 * lit[i + 1, j] + w11 * lit[i + 1, j + 1]
    # Burn scar: charcoal with grey ash patches; embers in spots, fading with time.
    ash = 0.06 + 0.07 * _value_noise(gx * 3.0, gy * 3.0, 1)
    spots = max(_value_noise(gx * 3.0, gy * 3.0, 2) - 0.35, 0.0) / 0.65
    ember = 0.6 * math.exp(-since / max(tr, 60.0)) * spots
    col[0] = ash * light + flame_gain * ember
    col[1] = 0.95 * ash * light + flame_gain * 0.25 * ember
    col[2] = 0.9 * ash * light + flame_gain * 0.04 * ember
    return 2
