"""Image degradations a real tanker camera adds to a clean render, as pure functions.

Each takes an H×W×3 uint8 sRGB image (and what else it needs) and returns a new one; none
changes the label. They are applied after rendering (``stereo_lightning.studio.degrade``), so
clean renders can be degraded again, differently, without rendering again. Arithmetic is in
float, in linear light where light adds up (noise, exposure, haze, blur), and rounded to uint8
once at the end.

- ``sensor_noise``: shot noise (Poisson in electrons, ``full_well_e`` at white) plus Gaussian
  read noise (``read_sigma_dn`` in 8-bit steps).
- ``exposure``: linear gain, then a display gamma (``gamma`` > 1 darkens mid-tones).
- ``motion_blur``: a line kernel of ``length_px`` at ``angle_deg`` (0 = along +u, image right).
- ``haze``: Koschmieder's law per pixel, I = J·e^(−βd) + A·(1 − e^(−βd)), with d the depth pass
  in metres and A the air-light colour.
- ``jpeg``: a JPEG round trip at ``quality``.
- ``lens_distortion``: Brown–Conrady radial (k1, k2) and tangential (p1, p2) distortion in
  normalised camera coordinates, applied by inverse mapping (each output pixel looks up where
  the ideal image had it); ``undistort_points`` inverts it for checks.
"""

from __future__ import annotations

import numpy as np

KINDS = ("sensor_noise", "exposure", "motion_blur", "haze", "jpeg", "lens_distortion")


def srgb_to_linear(image: np.ndarray) -> np.ndarray:
    c = np.asarray(image, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    c = np.clip(linear, 0.0, 1.0)
    srgb = np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.clip(np.rint(srgb * 255.0), 0, 255).astype(np.uint8)


def sensor_noise(
    image: np.ndarray, rng: np.random.Generator, full_well_e: float, read_sigma_dn: float
) -> np.ndarray:
    """Poisson shot noise at ``full_well_e`` electrons for white, plus Gaussian read noise."""
    linear = srgb_to_linear(image)
    if full_well_e > 0:
        linear = rng.poisson(linear * full_well_e) / full_well_e
    noisy = linear_to_srgb(linear).astype(np.float64)
    if read_sigma_dn > 0:
        noisy = noisy + rng.normal(0.0, read_sigma_dn, size=noisy.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def exposure(image: np.ndarray, gain: float, gamma: float = 1.0) -> np.ndarray:
    """``gain`` on linear light, then the encoded values raised to ``gamma``."""
    linear = np.clip(srgb_to_linear(image) * gain, 0.0, 1.0)
    encoded = linear_to_srgb(linear).astype(np.float64) / 255.0
    return np.clip(np.rint(255.0 * encoded**gamma), 0, 255).astype(np.uint8)


def blur_kernel(length_px: float, angle_deg: float) -> np.ndarray:
    """A point moving ``length_px`` pixels during the exposure: each kernel pixel weighs the
    length of the segment (centred, at ``angle_deg``) that crosses its square, so a 2-px blur
    spreads a point as ¼ ½ ¼ and a 9-px one over exactly 9 pixels; normalised to sum 1."""
    size = (int(np.ceil(length_px)) + 2) | 1
    centre = (size - 1) / 2
    direction = np.array([np.cos(np.radians(angle_deg)), -np.sin(np.radians(angle_deg))])
    start = np.array([centre, centre]) - direction * length_px / 2
    kernel = np.zeros((size, size))
    for row in range(size):
        for col in range(size):
            kernel[row, col] = _length_inside(start, direction, length_px, col, row)
    if kernel.sum() <= 0:  # a zero-length segment: the identity
        kernel[int(centre), int(centre)] = 1.0
    return kernel / kernel.sum()


def _length_inside(start, direction, length, col, row) -> float:
    """Length of start + t·direction, t in [0, length], inside the square of pixel (col, row)
    (Liang–Barsky clipping)."""
    low, high = 0.0, float(length)
    for axis, centre in ((0, col), (1, row)):
        d, p = direction[axis], start[axis]
        lo_edge, hi_edge = centre - 0.5, centre + 0.5
        if abs(d) < 1e-12:
            if not lo_edge <= p <= hi_edge:
                return 0.0
            continue
        t0, t1 = sorted(((lo_edge - p) / d, (hi_edge - p) / d))
        low, high = max(low, t0), min(high, t1)
        if high <= low:
            return 0.0
    return high - low


def motion_blur(image: np.ndarray, length_px: float, angle_deg: float) -> np.ndarray:
    import cv2

    if length_px <= 1.0:
        return image.copy()
    linear = srgb_to_linear(image)
    blurred = cv2.filter2D(
        linear, -1, blur_kernel(length_px, angle_deg), borderType=cv2.BORDER_REFLECT
    )
    return linear_to_srgb(blurred)


def haze(
    image: np.ndarray, depth_m: np.ndarray, beta_per_m: float, airlight: tuple[float, ...]
) -> np.ndarray:
    """Koschmieder: the scene's light decays as e^(−βd) and the air adds A(1 − e^(−βd)).
    Pixels with no depth (sky, inf) get the full air-light."""
    linear = srgb_to_linear(image)
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=np.inf, posinf=np.inf)
    transmission = np.exp(-beta_per_m * depth)[..., None]
    air = srgb_to_linear(np.asarray(airlight, dtype=np.float64).reshape(1, 1, 3) * 255.0)
    return linear_to_srgb(linear * transmission + air * (1.0 - transmission))


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    import cv2

    ok, data = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"JPEG encoding failed at quality {quality}")
    return cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1].copy()


def distort_points(xy: np.ndarray, k1: float, k2: float, p1: float, p2: float) -> np.ndarray:
    """Brown–Conrady on normalised coordinates (x = (u − cx)/f, y = (v − cy)/f)."""
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_points(
    xy_distorted: np.ndarray, k1: float, k2: float, p1: float, p2: float, iterations: int = 30
) -> np.ndarray:
    """The inverse of ``distort_points`` by fixed-point iteration (converges for the mild
    distortion of a real lens)."""
    xy = np.array(xy_distorted, dtype=np.float64)
    for _ in range(iterations):
        moved = distort_points(xy, k1, k2, p1, p2)
        xy = xy + (xy_distorted - moved)
    return xy


def lens_distortion(
    image: np.ndarray, focal_px: float, principal_px: tuple[float, float],
    k1: float, k2: float, p1: float, p2: float,
) -> np.ndarray:  # fmt: skip
    """The image a lens with these coefficients records of the ideal pinhole image: output
    pixel (u, v) is distorted position d; it shows what the ideal image had at undistort(d)."""
    import cv2

    height, width = image.shape[:2]
    cx, cy = principal_px
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    distorted = np.stack([(u - cx) / focal_px, (v - cy) / focal_px], axis=-1)
    ideal = undistort_points(distorted, k1, k2, p1, p2)
    map_u = (ideal[..., 0] * focal_px + cx - 0.5).astype(np.float32)
    map_v = (ideal[..., 1] * focal_px + cy - 0.5).astype(np.float32)
    linear = srgb_to_linear(image).astype(np.float32)
    warped = cv2.remap(linear, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return linear_to_srgb(warped)
