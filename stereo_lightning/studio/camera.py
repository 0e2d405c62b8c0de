"""The stereo rig of docs/thesis.md §1: intrinsics, poses, projection, triangulation.

World frame: origin midway between the cameras, +X aft (the viewing direction), +Y left as seen
looking aft, +Z up. Left camera at (0, +B/2, 0), right at (0, −B/2, 0), both looking along +X,
no toe-in, identical intrinsics, no distortion. A rig with a ``right_error``
(stereo_lightning/studio/rig_error.py) is the *true* rig of a miscalibrated render: its right
camera turned and its baseline scaled; the disparity and triangulation helpers below describe
the rectified nominal rig and ignore it.

Camera axes (the poses below, and every camera-frame quantity here) follow the computer-vision
convention: x right in the image, y down in the image, z forward along the optical axis, so the
depth of a point is its camera-frame z. Blender's camera looks down its local −Z with +Y up;
``blender_pose`` converts (it flips y and z), and equals Euler XYZ (90°, 0°, −90°) at the
camera's position.

Pixel coordinates are continuous: (0, 0) is the top-left corner of the top-left pixel, u grows
to the right and v downwards, so pixel (row i, column j) has its centre at (j + 0.5, i + 0.5)
and the principal point of a W×H image is (W/2, H/2), where Blender puts the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from stereo_lightning.rotations import euler_to_matrix
from stereo_lightning.studio.config import CameraConfig
from stereo_lightning.studio.rig_error import RightCameraError

LEFT, RIGHT = "left", "right"
SIDES = (LEFT, RIGHT)

# Columns: the world directions of the camera's x (right = −Y), y (down = −Z), z (forward = +X).
CAMERA_TO_WORLD_ROTATION = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CV_TO_BLENDER_AXES = np.diag([1.0, -1.0, -1.0, 1.0])
BLENDER_CAMERA_EULER_DEG = (90.0, 0.0, -90.0)


@dataclass(frozen=True)
class StereoRig:
    width: int
    height: int
    hfov_deg: float
    baseline_m: float
    right_error: RightCameraError = field(default_factory=RightCameraError)

    @classmethod
    def from_config(cls, camera: CameraConfig) -> StereoRig:
        """The nominal rig of a config (its calibration error is per sequence: ``with_error``)."""
        width, height = camera.resolution
        return cls(width, height, camera.hfov_deg, camera.baseline_m)

    def with_error(self, error: RightCameraError) -> StereoRig:
        return replace(self, right_error=error)

    @property
    def nominal(self) -> StereoRig:
        return replace(self, right_error=RightCameraError())

    # -- intrinsics ------------------------------------------------------------------------
    @cached_property
    def focal_px(self) -> float:
        """Horizontal sensor fit: the image width spans the horizontal field of view."""
        return (self.width / 2.0) / np.tan(np.radians(self.hfov_deg) / 2.0)

    @property
    def principal_point(self) -> tuple[float, float]:
        return self.width / 2.0, self.height / 2.0

    @property
    def vfov_deg(self) -> float:
        return float(np.degrees(2.0 * np.arctan((self.height / 2.0) / self.focal_px)))

    @cached_property
    def K(self) -> np.ndarray:
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0.0, cx], [0.0, self.focal_px, cy], [0.0, 0.0, 1.0]])

    def window(self, origin_px: tuple[int, int], size_px: tuple[int, int]) -> CroppedRig:
        """The rig whose images are the (width, height) ``size_px`` window at column, row
        ``origin_px`` of this one's, in both views alike: the same cameras and focal length,
        the principal point moved by the origin (a crop stays rectified)."""
        (c0, r0), (width, height) = origin_px, size_px
        if not (0 <= c0 and c0 + width <= self.width and 0 <= r0 and r0 + height <= self.height):
            raise ValueError(
                f"a {width}x{height} window at ({c0}, {r0}) is not inside the {self.width}x"
                f"{self.height} images"
            )
        cx, cy = self.principal_point
        hfov = float(np.degrees(2 * np.arctan(width / 2 / self.focal_px)))
        return CroppedRig(width, height, hfov, self.baseline_m, self.right_error,
                          (cx - c0, cy - r0))  # fmt: skip

    # -- extrinsics ------------------------------------------------------------------------
    def centre(self, side: str) -> np.ndarray:
        half = self.baseline_m / 2.0
        if _side(side) == LEFT:
            return np.array([0.0, half, 0.0])
        return np.array([0.0, half - self.baseline_m * self.right_error.baseline_scale, 0.0])

    def rotation(self, side: str) -> np.ndarray:
        """Camera-to-world rotation (columns: the camera's x, y, z axes in the world)."""
        if _side(side) == LEFT or self.right_error.is_nominal:
            return CAMERA_TO_WORLD_ROTATION
        return self.right_error.rotation() @ CAMERA_TO_WORLD_ROTATION

    def pose(self, side: str) -> np.ndarray:
        """Camera-to-world 4×4 transform, computer-vision camera axes (see module docstring)."""
        pose = np.eye(4)
        pose[:3, :3] = self.rotation(side)
        pose[:3, 3] = self.centre(side)
        return pose

    def blender_pose(self, side: str) -> np.ndarray:
        """Camera-to-world 4×4 transform in Blender's camera axes (x right, y up, looks −z)."""
        return self.pose(side) @ CV_TO_BLENDER_AXES

    # -- projection ------------------------------------------------------------------------
    def to_camera(self, points_world, side: str) -> np.ndarray:
        points = np.asarray(points_world, dtype=float)
        return (points - self.centre(side)) @ self.rotation(side)

    def project(self, points_world, side: str) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) -> pixel coordinates (..., 2) and depth (...,) in metres.

        Depth is the camera-frame z; points behind the camera get a negative depth and a
        meaningless pixel, so callers test ``depth > 0``.
        """
        camera = self.to_camera(points_world, side)
        depth = camera[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.focal_px * camera[..., 0] / depth + self.principal_point[0]
            v = self.focal_px * camera[..., 1] / depth + self.principal_point[1]
        return np.stack([u, v], axis=-1), depth

    def back_project(self, pixels, depth, side: str) -> np.ndarray:
        """Pixel coordinates (..., 2) and depth (...,) -> world points (..., 3)."""
        pixels = np.asarray(pixels, dtype=float)
        depth = np.asarray(depth, dtype=float)
        cx, cy = self.principal_point
        camera = np.stack(
            [
                (pixels[..., 0] - cx) * depth / self.focal_px,
                (pixels[..., 1] - cy) * depth / self.focal_px,
                depth,
            ],
            axis=-1,
        )
        return camera @ self.rotation(side).T + self.centre(side)

    @property
    def true_baseline_m(self) -> float:
        return self.baseline_m * self.right_error.baseline_scale

    def disparity(self, depth):
        """Horizontal disparity u_left − u_right in pixels of a point at ``depth``: f·B/Z, B the
        true baseline (the rectified pair's: a turned right camera is not modelled here)."""
        return self.focal_px * self.true_baseline_m / np.asarray(depth, dtype=float)

    def depth_from_disparity(self, disparity):
        return self.focal_px * self.true_baseline_m / np.asarray(disparity, dtype=float)

    def triangulate(self, pixels_left, pixels_right) -> np.ndarray:
        """World points from matched pixels of the rectified pair (rows agree up to noise)."""
        left = np.asarray(pixels_left, dtype=float)
        right = np.asarray(pixels_right, dtype=float)
        depth = self.depth_from_disparity(left[..., 0] - right[..., 0])
        row = (left[..., 1] + right[..., 1]) / 2.0
        return self.back_project(np.stack([left[..., 0], row], axis=-1), depth, LEFT)

    # -- visibility ------------------------------------------------------------------------
    def in_image(self, points_world, side: str, min_depth_m: float = 0.1) -> np.ndarray:
        """Which points project inside the image, in front of the camera."""
        pixels, depth = self.project(points_world, side)
        return (
            (depth > min_depth_m)
            & (pixels[..., 0] >= 0)
            & (pixels[..., 0] <= self.width)
            & (pixels[..., 1] >= 0)
            & (pixels[..., 1] <= self.height)
        )

    @cached_property
    def _frustum_normals(self) -> np.ndarray:
        """Inward unit normals (camera frame) of the four side planes of the view pyramid."""
        f = self.focal_px
        cx, cy = self.principal_point
        normals = np.array(
            [
                [f, 0.0, cx],  # u >= 0
                [-f, 0.0, self.width - cx],  # u <= W
                [0.0, f, cy],  # v >= 0
                [0.0, -f, self.height - cy],  # v <= H
            ]
        )
        return normals / np.linalg.norm(normals, axis=1, keepdims=True)

    def frustum_clearance(self, points_world, side: str) -> np.ndarray:
        """Distance (m) from each point to the nearest side plane of the view pyramid; negative
        outside. A sphere of radius r is wholly in the image iff its centre's clearance >= r
        (and it lies in front of the camera): the image of a sphere lies inside the rectangle
        exactly when the sphere lies inside the pyramid of rays through the rectangle."""
        camera = self.to_camera(points_world, side)
        return np.min(camera @ self._frustum_normals.T, axis=-1)

    def sphere_fully_visible(self, centres_world, radius_m: float) -> np.ndarray:
        """Whether a sphere at each centre is wholly inside both images."""
        visible = np.ones(np.shape(centres_world)[:-1], dtype=bool)
        for side in SIDES:
            depth = self.to_camera(centres_world, side)[..., 2]
            visible &= (depth > radius_m) & (
                self.frustum_clearance(centres_world, side) >= radius_m
            )
        return visible

    def sphere_image_centre(self, centre_world, side: str, radius_m: float) -> np.ndarray:
        """The (u, v) centre of a sphere's image. Its outline is an ellipse whose centre lies
        slightly farther from the principal point than the projected centre (perspective):
        what an unbiased centroid of the rendered sphere measures."""
        camera = self.to_camera(np.asarray(centre_world, dtype=float), side)
        alpha = np.arctan2(np.hypot(camera[0], camera[1]), camera[2])
        beta = np.arcsin(radius_m / np.linalg.norm(camera))
        rho = self.focal_px * (np.tan(alpha - beta) + np.tan(alpha + beta)) / 2
        direction = camera[:2] / max(np.hypot(camera[0], camera[1]), 1e-12)
        return np.array(self.principal_point) + rho * direction

    def card(self) -> dict:
        """The rig as recorded in dataset.json."""
        return {
            "K": self.K.tolist(),
            "focal_px": self.focal_px,
            "principal_point_px": list(self.principal_point),
            "resolution": [self.width, self.height],
            "hfov_deg": self.hfov_deg,
            "vfov_deg": self.vfov_deg,
            "baseline_m": self.baseline_m,
            "camera_axes": "x right, y down, z forward (optical axis); camera-to-world 4x4",
            "pose_left": self.pose(LEFT).tolist(),
            "pose_right": self.pose(RIGHT).tolist(),
            "right_error": self.right_error.card(),
            "blender_pose_left": self.blender_pose(LEFT).tolist(),
            "blender_pose_right": self.blender_pose(RIGHT).tolist(),
            "blender_camera_euler_deg": list(BLENDER_CAMERA_EULER_DEG),
            "pixel_origin": "top-left corner of the top-left pixel; u right, v down",
        }


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"camera side must be 'left' or 'right', not {side!r}")
    return side


def rotation_matrix(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll): Blender's 'XYZ' Euler with (roll, pitch, yaw)."""
    return euler_to_matrix((roll_deg, pitch_deg, yaw_deg))


@dataclass(frozen=True)
class CroppedRig(StereoRig):
    """A window of another rig's images (``StereoRig.window``): its focal length is the
    parent's (``hfov_deg`` is the window's own field of view, which gives it back) and its
    principal point is where the parent's optical axis falls in the window."""

    principal_px: tuple[float, float] = (0.0, 0.0)

    @property
    def principal_point(self) -> tuple[float, float]:
        return self.principal_px
