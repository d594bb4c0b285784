"""The robot's depth camera: a Kinect-like pinhole model, rendered headless by PyBullet.

Frames: the sensor frame is REP 103 (x along the optical axis, y left, z up), the
``camera_link`` of the TurtleBot model. Pixels: column u grows to the right, row v
downward; a point (x, y, z) in the sensor frame has image coordinates
``u = cx − fx·y/x``, ``v = cy − fy·z/x`` and is seen in pixel (round(u), round(v)).
``cx = W/2`` and ``cy = H/2 − 1``: that is where PyBullet's TinyRenderer samples its
pixels (it samples pixel corners, counting rows from the bottom), measured against a
tilted wall and the floor to 0.2 mm; with these centres a projected point and the
rendered image agree to the pixel.
Depth is the distance along the optical axis (x), as a Kinect reports it, in metres;
0 means "no reading" (nearer than ``min_range``, farther than ``max_range``, or sky).

The field of view is the Kinect's nominal 57° × 43° at any resolution, so pixels are
not quite square (fx ≠ fy by 5 % at 4:3); that keeps the field of view exact, which
matters more here than square pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraSpec", "DepthImage", "DepthNoise"]


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """Resolution (pixels), field of view (degrees) and range (m) of the depth camera.

    ``near``/``far`` are the renderer's clip planes; readings outside
    [``min_range``, ``max_range``] — the Kinect's 0.5–4.5 m — are reported as 0.
    """

    width: int = 160
    height: int = 120
    hfov_deg: float = 57.0
    vfov_deg: float = 43.0
    min_range: float = 0.5
    max_range: float = 4.5
    near: float = 0.05
    far: float = 10.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 8 <= value <= 4096):
                raise ValueError(f"CameraSpec.{name} must be an integer in 8–4096, got {value!r}")
        for name in ("hfov_deg", "vfov_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 1.0 <= value <= 170.0):
                raise ValueError(f"CameraSpec.{name} must be in 1–170 degrees, got {value!r}")
        if not (0 < self.near < self.min_range < self.max_range < self.far):
            raise ValueError(
                "CameraSpec needs 0 < near < min_range < max_range < far, got "
                f"{self.near}, {self.min_range}, {self.max_range}, {self.far}"
            )

    @property
    def fx(self) -> float:
        """Horizontal focal length, pixels."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        """Vertical focal length, pixels."""
        return 0.5 * self.height / math.tan(math.radians(self.vfov_deg) / 2)

    @property
    def cx(self) -> float:
        """Image coordinate of the optical axis, columns (see the module docstring)."""
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        """Image coordinate of the optical axis, rows (see the module docstring)."""
        return 0.5 * self.height - 1.0

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image coordinates of points (n, 3) in the sensor frame.

        Returns (u, v) (n,) each — the point is seen in pixel (round(u), round(v)) — and a
        mask (n,) of points in front of the camera whose pixel is inside the image (the
        range is not checked here).
        """
        p = np.asarray(points, dtype=np.float64)
        x = p[:, 0]
        ahead = x > 1e-6
        safe = np.where(ahead, x, 1.0)
        u = self.cx - self.fx * p[:, 1] / safe
        v = self.cy - self.fy * p[:, 2] / safe
        inside = (ahead & (u >= -0.5) & (u < self.width - 0.5)
                  & (v >= -0.5) & (v < self.height - 0.5))  # fmt: skip
        return u, v, inside

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3): per pixel, the ray it samples in the sensor frame, scaled to x = 1
        (so a ray's length parameter is the depth)."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        return np.stack(np.broadcast_arrays(1.0, -u[None, :], -v[:, None]), axis=-1)

    def projection_matrix(self) -> list[float]:
        """The OpenGL projection matrix (column-major, 16) PyBullet renders with."""
        n, f = self.near, self.far
        r = n * math.tan(math.radians(self.hfov_deg) / 2)
        t = n * math.tan(math.radians(self.vfov_deg) / 2)
        # glFrustum(-r, r, -t, t, n, f)
        return [n / r, 0.0, 0.0, 0.0,
                0.0, n / t, 0.0, 0.0,
                0.0, 0.0, -(f + n) / (f - n), -1.0,
                0.0, 0.0, -2.0 * f * n / (f - n), 0.0]  # fmt: skip

    def linear_depth(self, buffer: np.ndarray) -> np.ndarray:
        """Metric depth (m, along the optical axis) from PyBullet's depth buffer in [0, 1]."""
        n, f = self.near, self.far
        return f * n / (f - (f - n) * np.asarray(buffer, dtype=np.float64))


@dataclass(frozen=True, slots=True)
class DepthNoise:
    """The Kinect's depth noise: axial σ(z) = a + b·(z − c)², lateral σ = k·z / f.

    Defaults from Nguyen, Izadi & Lovell, "Modeling Kinect Sensor Noise for Improved 3D
    Reconstruction and Tracking" (3DIMPVT 2012): a = 1.2 mm, b = 1.9 mm/m², c = 0.4 m
    (surfaces at 10–60° to the sensor), and lateral noise of about 0.8 px at the Kinect's
    native 640-pixel width (f = 585 px). ``enabled=False`` gives an ideal sensor.
    """

    enabled: bool = True
    axial_a: float = 0.0012  # m
    axial_b: float = 0.0019  # 1/m
    axial_c: float = 0.4  # m
    lateral_px: float = 0.8  # pixels at the native resolution
    native_focal_px: float = 585.0

    def __post_init__(self) -> None:
        for name in ("axial_a", "axial_b", "axial_c", "lateral_px", "native_focal_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"DepthNoise.{name} must be ≥ 0, got {value!r}")

    def axial_sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        """σ of depth (m) at depth z (m); grows with the square of the distance."""
        if not self.enabled:
            return 0.0 * np.asarray(z)
        return self.axial_a + self.axial_b * (np.asarray(z) - self.axial_c) ** 2

    def lateral_sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        """σ (m) across the optical axis at depth z (m)."""
        if not self.enabled:
            return 0.0 * np.asarray(z)
        return self.lateral_px * np.asarray(z) / self.native_focal_px


@dataclass(frozen=True, slots=True)
class DepthImage:
    """One rendered frame of the depth camera.

    ``depth`` (H, W) float32, metres along the optical axis, 0 where there is no reading;
    ``body`` and ``link`` (H, W) int32: the PyBullet body id and link index seen at each
    pixel (−1: nothing; link −1 is a body's base). ``stamp`` in seconds.
    """

    stamp: float
    depth: np.ndarray
    body: np.ndarray
    link: np.ndarray
