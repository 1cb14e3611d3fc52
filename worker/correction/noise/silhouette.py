"""Occlusion by a depth-buffer silhouette (a second occlusion model beside the capsule rays).

The capsule model (:func:`worker.correction.simulator.occlusion`) asks whether the ray from the
lens to a joint passes through another body part. A depth sensor decides differently: it sees a
depth image, and a joint is hidden when the depth the sensor measured at the joint's pixel is
clearly in front of the joint. This module renders that image coarsely: every capsule is
sampled along its axis, each sample is a disc (its radius over its depth, in normalised image
units) at the depth of its front surface, and the image is *dilated* by ``dilation`` pixels, as a
depth map's edges bleed. A joint is occluded when the nearest covering disc is more than the
joint's own thickness (the largest radius of its capsules) plus ``margin_m`` in front of it.
The decisions differ from the ray test near silhouette edges (dilated), for parallel limbs (the
thickness tolerance) and for joints behind their own limb seen end-on.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray

SAMPLES_PER_CAPSULE = 6
PIXEL_RAD = 0.0035
"""Angular size of a Kinect v1 depth pixel (57° over 320 columns at QVGA), radians."""


def silhouette_occlusion(
    points: FloatArray,
    *,
    margin_m: float = 0.04,
    dilation: float = 2.0,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Which joints the rendered depth silhouette hides, and the surface in front of them.

    Parameters
    ----------
    points : ndarray of shape (n_frames, 20, 3)
        Camera space, metres, the lens at the origin looking along +z.
    margin_m : float
        How much nearer than the joint's own surface the depth must be.
    dilation : float
        Pixels by which every disc is grown.

    Returns
    -------
    occluded : ndarray of shape (n_frames, 20) of bool
    surface : ndarray of shape (n_frames, 20, 3)
        For occluded joints the point on the ray at the measured depth (the joint elsewhere).
    """
    from worker.correction.simulator import _CAP_A, _CAP_B, _CAP_R

    n_j = skeleton.N_JOINTS
    s = np.linspace(0.0, 1.0, SAMPLES_PER_CAPSULE)
    a = points[:, _CAP_A]
    b = points[:, _CAP_B]
    centres = a[:, :, None, :] + (b - a)[:, :, None, :] * s[None, None, :, None]
    centres = centres.reshape(points.shape[0], -1, 3)  # (n, C·S, 3)
    radii = np.repeat(_CAP_R, SAMPLES_PER_CAPSULE)
    z_c = np.maximum(centres[..., 2], 0.3)
    uv_c = centres[..., :2] / z_c[..., None]
    z_j = np.maximum(points[..., 2], 0.3)
    uv_j = points[..., :2] / z_j[..., None]
    gap = np.linalg.norm(uv_j[:, :, None, :] - uv_c[:, None, :, :], axis=-1)  # (n, 20, C·S)
    cover = gap < (radii[None, None, :] / z_c[:, None, :] + dilation * PIXEL_RAD)
    front = z_c - radii[None, :]
    depth = np.where(cover, front[:, None, :], np.inf).min(axis=-1)  # (n, 20)
    incident = (_CAP_A[None, :] == np.arange(n_j)[:, None]) | (
        _CAP_B[None, :] == np.arange(n_j)[:, None]
    )
    thickness = np.where(incident, _CAP_R[None, :], 0.0).max(axis=1)  # (20,)
    occluded = depth < z_j - thickness[None, :] - margin_m
    ratio = np.where(occluded, depth / z_j, 1.0)
    surface = points * ratio[..., None]
    return np.asarray(occluded, dtype=np.bool_), np.asarray(surface, dtype=np.float64)
