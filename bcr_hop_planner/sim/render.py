"""Offscreen rendering of simulated hops: frames and an animated GIF (Pillow).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported: set
``MUJOCO_GL=egl`` (or ``osmesa``) in the environment before anything imports ``mujoco``
(``bcr-hop sim --render`` does it for you). On Debian the libraries are ``libegl1`` and
``libgl1`` (EGL, with Mesa's software rasteriser when there is no GPU) or ``libosmesa6``.
"""

from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.sim.mujoco_model import SimModel


def render_frames(sim: SimModel, frames_qpos: np.ndarray, width: int = 320,
                  height: int = 240, distance: float = 1.15, azimuth: float = 150.0,
                  elevation: float = -12.0) -> list[np.ndarray]:
    """Render each qpos snapshot with a fixed camera aimed at the mean COM of the snapshots.

    Args:
        sim: The simulated robot.
        frames_qpos: (N, nq) MuJoCo qpos snapshots.
        width: Image width [px].
        height: Image height [px].
        distance: Camera distance to the aim point [m].
        azimuth: Camera azimuth [deg].
        elevation: Camera elevation [deg].

    Returns:
        N RGB images, (height, width, 3) uint8.

    Raises:
        ConfigError: Wrong snapshot size or image size.
    """
    frames_qpos = np.asarray(frames_qpos, dtype=float)
    if frames_qpos.ndim != 2 or frames_qpos.shape[1] != sim.model.nq:
        raise ConfigError(
            f'frames_qpos must be (N, {sim.model.nq}), got shape {frames_qpos.shape}')
    if width < 16 or height < 16:
        raise ConfigError(f'image size too small: {width=}, {height=}')
    data = mujoco.MjData(sim.model)
    renderer = mujoco.Renderer(sim.model, height=height, width=width)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = distance, azimuth, elevation
    centres = []
    for qpos in frames_qpos:     # a fixed camera on the mean COM: static background, small GIF
        data.qpos[:] = qpos
        mujoco.mj_kinematics(sim.model, data)
        mujoco.mj_comPos(sim.model, data)
        centres.append(data.subtree_com[sim.root_body_id].copy())
    centre = np.mean(centres, axis=0) if centres else np.zeros(3)
    camera.lookat[:] = [centre[0], centre[1], 0.24]
    images = []
    try:
        for qpos in frames_qpos:
            data.qpos[:] = qpos
            mujoco.mj_forward(sim.model, data)
            renderer.update_scene(data, camera)
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return images


def write_gif(images: Sequence[np.ndarray], path: str, fps: float = 25.0,
              colors: int = 64) -> int:
    """Write images as a looping animated GIF; return the file size [bytes].

    Args:
        images: RGB uint8 images of one size.
        path: Output file.
        fps: Frames per second [Hz].
        colors: Palette size (smaller files with fewer colours).
    """
    from PIL import Image

    if not images:
        raise ConfigError('no image to write')
    if not fps > 0.0 or not math.isfinite(fps):
        raise ConfigError(f'fps must be > 0, got {fps=}')
    frames = [Image.fromarray(np.asarray(image, dtype=np.uint8)).convert(
        'P', palette=Image.Palette.ADAPTIVE, colors=colors) for image in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], loop=0,
                   duration=int(round(1000.0 / fps)), optimize=True, disposal=1)
    import os
    return os.path.getsize(path)
