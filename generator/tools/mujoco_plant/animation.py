"""An animated GIF of the arm over the run, with the end effector's reference and actual paths.

Rendered by MuJoCo's offscreen renderer (MUJOCO_GL=egl unless set otherwise: libegl1 and
libgl1-mesa-dri on Debian) from the scene's capsules; where no GL context can be made, a matplotlib
3D stick figure of the same bodies (MuJoCo's kinematics, no GL). The end effector is the frame of the
first leaf body's tip (its frame + twice its centre of mass offset, `scene.tip`; the frame origin itself,
`forward_kinematics`' point, is a leaf link's joint). The camera looks at the bodies' swept volume
along its thinnest principal direction (a planar arm: square onto its plane), else from a 3/4 view.
"""

from __future__ import annotations

import io
from pathlib import Path

import mujoco
import numpy as np

from ...emit.writer import write_recorded
from .scene import tip

FRAMES = 60
FPS = 15
SIZE = (360, 480)  # height, width in pixels
REFERENCE_RGBA = (0.1, 0.65, 0.2, 0.45)  # a translucent band, the actual path a line inside it
ACTUAL_RGBA = (0.85, 0.25, 0.1, 1.0)


def body_positions(model: mujoco.MjModel, dof: tuple[int, ...], qs: np.ndarray) -> np.ndarray:
    """(frames, bodies + 1, 3): the world positions of every body's frame at each q (mj_kinematics), and
    last the tips of the leaf bodies (`scene.tip`, one per frame: the first leaf's, the end effector)."""
    data = mujoco.MjData(model)
    leaf = leaf_body(model)
    out = np.zeros((len(qs), model.nbody + 1, 3))
    for k, q in enumerate(qs):
        data.qpos[list(dof)] = q
        mujoco.mj_kinematics(model, data)
        out[k, :-1] = data.xpos
        out[k, -1] = data.xpos[leaf] + data.xmat[leaf].reshape(3, 3) @ tip(np.asarray(model.body_ipos[leaf]))
    return out


def leaf_body(model: mujoco.MjModel) -> int:
    """The first body (in MuJoCo's order) that has a joint and no child with one."""
    moving = [b for b in range(1, model.nbody) if model.body_jntnum[b] > 0]
    parents = {int(model.body_parentid[b]) for b in moving}
    return next(b for b in moving if b not in parents)


def camera_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector the camera looks along: the swept points' direction of least variance, pointing
    down (or horizontal), when that variance is small against the largest; else a 3/4 view."""
    centred = points - points.mean(axis=0)
    values, vectors = np.linalg.eigh(centred.T @ centred)
    direction = vectors[:, 0] if values[0] <= 1e-3 * values[-1] else np.array([-1.0, -1.0, -0.7])
    direction = direction / np.linalg.norm(direction)
    return -direction if direction[2] > 0 else direction


def _frames(t: np.ndarray) -> np.ndarray:
    return np.unique(np.linspace(0, len(t) - 1, min(FRAMES, len(t))).round().astype(int))


def write_animation(model: mujoco.MjModel, dof: tuple[int, ...], t: np.ndarray, q: np.ndarray, q_d: np.ndarray,
                    path: Path, renderer: str = "auto") -> tuple[Path, str]:
    """The GIF at `path` and what drew it ("MuJoCo (EGL)" or "matplotlib"); `renderer` forces one."""
    frames = _frames(t)
    actual, reference = body_positions(model, dof, q[frames]), body_positions(model, dof, q_d[frames])
    images = None
    if renderer in ("auto", "mujoco"):
        try:
            images, used = _mujoco_images(model, dof, t[frames], q[frames], actual, reference), "MuJoCo"
        except Exception as exc:  # no GL context here (no EGL, no display): matplotlib draws the same bodies
            if renderer == "mujoco":
                raise RuntimeError(f"MuJoCo's offscreen renderer: {exc}") from exc
    if images is None:
        images, used = _matplotlib_images(model, t[frames], actual, reference), "matplotlib"
    from PIL import Image

    pictures = [Image.fromarray(image) for image in images]
    image = io.BytesIO()
    pictures[0].save(image, format="GIF", save_all=True, append_images=pictures[1:], duration=int(1000 / FPS), loop=0)
    write_recorded(image.getvalue(), path)
    return path, used


def _mujoco_images(model, dof, times, qs, actual, reference) -> list[np.ndarray]:
    from PIL import Image, ImageDraw

    data = mujoco.MjData(model)
    swept = np.concatenate([actual.reshape(-1, 3), reference.reshape(-1, 3)])
    camera = mujoco.MjvCamera()
    camera.lookat[:] = 0.5 * (swept.min(axis=0) + swept.max(axis=0))
    camera.distance = 1.6 * max(float(np.max(np.linalg.norm(swept - camera.lookat, axis=1))), 0.05) / np.tan(np.pi / 8)
    direction = camera_direction(swept)
    camera.azimuth = float(np.degrees(np.arctan2(direction[1], direction[0])))
    camera.elevation = float(np.degrees(np.arcsin(np.clip(direction[2], -0.999, 0.999))))
    width = 0.004 * camera.distance
    out = []
    with mujoco.Renderer(model, *SIZE) as renderer:
        for k, q in enumerate(qs):
            data.qpos[list(dof)] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            _path(renderer.scene, actual[:k + 1, -1], width, ACTUAL_RGBA)
            _path(renderer.scene, reference[:, -1], 3.0 * width, REFERENCE_RGBA)
            image = Image.fromarray(renderer.render())
            label = f"t = {times[k]:.2f} s   end effector: reference (green band), actual (red)"
            ImageDraw.Draw(image).text((8, 8), label, fill=(20, 20, 20))
            out.append(np.asarray(image))
    return out


def _path(scene: mujoco.MjvScene, points: np.ndarray, width: float, rgba) -> None:
    """Capsules along consecutive points, appended to the scene's geoms (as many as fit)."""
    for a, b in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom or np.linalg.norm(b - a) < 1e-9:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.array(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
        scene.ngeom += 1


def _matplotlib_images(model, times, actual, reference) -> list[np.ndarray]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parents = model.body_parentid
    swept = np.concatenate([actual.reshape(-1, 3), reference.reshape(-1, 3)])
    lo, hi = swept.min(axis=0), swept.max(axis=0)
    half = 0.55 * max(float(np.max(hi - lo)), 0.05)
    centre = 0.5 * (lo + hi)
    out = []
    for k in range(len(times)):
        fig = plt.figure(figsize=(SIZE[1] / 100, SIZE[0] / 100), dpi=100)
        ax = fig.add_subplot(projection="3d")
        segments = [(parents[body], body) for body in range(1, model.nbody)] + [(leaf_body(model), model.nbody)]
        for a, b in segments:
            ax.plot(*actual[k, [a, b]].T, color="slategray", lw=4, marker="o", ms=4)
        ax.plot(*actual[:k + 1, -1].T, color=ACTUAL_RGBA[:3], lw=3, label="actual end effector")
        ax.plot(*reference[:, -1].T, color=REFERENCE_RGBA[:3], lw=1.5, label="reference")
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
               zlim=(centre[2] - half, centre[2] + half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)",
               title=f"t = {times[k]:.2f} s")
        ax.legend(loc="upper left", fontsize=7)
        fig.canvas.draw()
        out.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    return out
