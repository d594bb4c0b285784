"""``gesturebot picture``: PNGs of the simulated world and of what the robot sees.

Left: the scene from a third-person camera. Right: the robot's depth image (bright near,
dark far, black no reading) with each tracked user's skeleton drawn over it, joints
coloured by confidence (green tracked, amber estimated, red lost). The camera images are
PyBullet's own; the skeletons are drawn with Pillow and every figure is laid out, titled
and written by :mod:`gesturebot.figures` (matplotlib).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..sensing.skeleton import BONES, JOINT_INDEX, SkeletonFrame
from .camera import CameraSpec

__all__ = ["BONES", "CONFIDENCE_COLOURS", "body_gesture_strips", "colorize_depth",
           "draw_skeleton", "gesture_pictures", "scene_picture"]  # fmt: skip
#: m: where the person of the gesture strip stands (a framing for the figure, closer than
#: the standing distance of the studies so that the arms read at 160 px)
_STRIP_X = 3.6


def colorize_depth(depth: np.ndarray, near: float = 0.5, far: float = 4.5) -> np.ndarray:
    """(H, W) depth in metres → (H, W, 3) uint8 through matplotlib's ``magma`` colour map
    (bright near, dark far); black where there is no reading (0)."""
    from matplotlib import colormaps

    depth = np.asarray(depth, dtype=np.float64)
    t = np.clip((depth - near) / (far - near), 0.0, 1.0)
    rgb = (colormaps["magma"](1.0 - 0.85 * t)[..., :3] * 255).astype(np.uint8)
    rgb[depth <= 0] = 0
    return rgb


#: joint colour by tracker confidence: tracked, estimated (occluded), lost
CONFIDENCE_COLOURS = {1.0: (40, 220, 60), 0.5: (255, 176, 0), 0.0: (230, 30, 30)}


def draw_skeleton(img: np.ndarray, frame: SkeletonFrame, camera: CameraSpec) -> None:
    """Draw ``frame`` (sensor frame) over ``img`` (H, W, 3) uint8, an image of the camera's
    view at any scale of the camera's resolution, in place: bones white, joints coloured by
    confidence (:data:`CONFIDENCE_COLOURS`). Drawn with Pillow."""
    from PIL import Image, ImageDraw

    scale = img.shape[1] / camera.width
    u, v, _ = camera.project(frame.positions)
    pts = np.stack([u * scale, v * scale], axis=1)
    ok = np.isfinite(pts).all(axis=1)
    pil = Image.fromarray(np.ascontiguousarray(img, dtype=np.uint8))
    draw = ImageDraw.Draw(pil)
    width = max(1, round(scale))
    for a, b in BONES:
        i, j = JOINT_INDEX[a], JOINT_INDEX[b]
        if ok[i] and ok[j]:
            draw.line([tuple(pts[i]), tuple(pts[j])], fill=(255, 255, 255), width=width)
    r = 2 * width
    for j in np.flatnonzero(ok):
        x, y = pts[j]
        colour = CONFIDENCE_COLOURS.get(float(frame.confidence[j]), (0, 0, 0))
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour)
    img[...] = np.asarray(pil)


def scene_picture(path: str | Path, seed: int = 0) -> Path:
    """Build a scene (robot, an adult waving, a child), let the tracker acquire both,
    hide the adult's left hand behind a box, and write the picture to ``path``."""
    from .tracker import TrackerConfig
    from .world import World

    camera = CameraSpec(width=320, height=240)
    with World(seed=seed) as world:
        robot = world.add_turtlebot()
        adult = world.add_humanoid(1.80, x=3.4, y=0.3, yaw=math.pi)
        world.add_humanoid(1.25, x=3.6, y=-1.1, yaw=math.pi - 0.3)

        def wave(t: float) -> dict[str, float]:
            return {"right_shoulder_abduction": 2.3 + 0.35 * math.sin(3.0 * t),
                    "right_elbow_flexion": 0.6, "left_shoulder_flexion": 0.35,
                    "left_elbow_flexion": 0.9}  # fmt: skip

        adult.script = wave
        tracker = world.add_tracker(robot, TrackerConfig(calibration_delay=1.0), camera)
        world.run(1.3)  # both users calibrate and are tracked
        # then a box floats in on the line from the camera to the adult's left hand, 60 %
        # of the way: the hand is hidden, and estimated from where it was
        cam, _ = robot.camera_pose()
        hand = adult.joint_positions()[JOINT_INDEX["left_hand"]]
        at = cam + 0.6 * (hand - cam)
        world.add_box((0.12, 0.22, 0.22), x=float(at[0]), y=float(at[1]), z=float(at[2]),
                      rgba=(0.55, 0.45, 0.3, 1.0))  # fmt: skip
        world.run(0.3)
        frames = tracker.poll()
        scene = world.render_view(eye=(-1.3, -1.9, 1.6), target=(1.7, 0.0, 0.7),
                                  width=480, height=360)  # fmt: skip
        image = tracker.image
        assert image is not None
        depth = colorize_depth(image.depth, camera.min_range, camera.max_range)
        depth = np.repeat(np.repeat(depth, 3, axis=0), 3, axis=1)[::2, ::2]  # 1.5x: 480 × 360
        latest: dict[int, SkeletonFrame] = {}
        for f in frames:
            latest[f.user_id] = f
        for f in latest.values():
            draw_skeleton(depth, f, camera)
    from ..figures import image_figure, save

    fig = image_figure([(scene, "the scene: a TurtleBot 2, an adult waving, a child; a box "
                                "hides the adult's left hand"),
                        (depth, "the robot's depth image (bright near, dark far) and the "
                                "skeletons:\njoints green tracked, amber estimated, red lost")],
                       "gesturebot picture: the simulated world and what the robot sees",
                       panel_inches=4.6)  # fmt: skip
    return save(fig, path)


def gesture_pictures(strip_path: str | Path, plot_path: str | Path, seed: int = 0) -> tuple:
    """The paper's four gestures by the ideal user: a strip of frames (rows: gestures;
    columns: five moments of the gesture, seen from in front of the person) and plots of
    the 6-D hand trajectories as the tracker saw them (one panel per gesture)."""
    from ..figures import image_figure, save, trajectories_figure
    from .gestures import PAPER_GESTURES
    from .tracker import TrackerConfig
    from .users import SimUser
    from .world import World

    user = SimUser()
    rng = np.random.default_rng(seed)
    tiles_all, panels = [], []
    with World(seed=seed) as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(user.height, x=_STRIP_X, y=0.0)
        tracker = world.add_tracker(robot, TrackerConfig(calibration_delay=0.5))
        world.run(1.0)
        for name in PAPER_GESTURES:
            perf = user.perform(name, rng)
            start = world.time
            a, b = perf.segment
            moments = [start + a + (b - a) * f for f in (0.1, 0.3, 0.5, 0.7, 0.9)]
            tiles = []
            tracker.poll()
            human.script = perf.script(start, human.pose())
            frames = []
            for m in moments:
                world.run(max(0.0, m - world.time))
                frames += tracker.poll()
                tiles.append(world.render_view(eye=(1.9, 0.0, 1.25), target=(_STRIP_X, 0.0, 1.05),
                                               width=160, height=200, fov_deg=55.0))  # fmt: skip
            world.run(max(0.0, start + perf.duration - world.time))
            human.script = None
            frames += tracker.poll()
            mine = [f for f in frames if tracker.owner(f.user_id) is human]
            from ..sensing.features import hands_minus_torso

            feats = hands_minus_torso(mine, start + a, start + b)
            tiles_all += [(tile, f"{name}, t = {m - start - a:.2f} s")
                          for tile, m in zip(tiles, moments, strict=True)]  # fmt: skip
            panels.append((name, feats, 30.0))
    strip = image_figure(tiles_all, "The paper's four gestures by the ideal user: five "
                         "moments of each (t from the gesture's start)", columns=5,
                         panel_inches=1.9)  # fmt: skip
    plot = trajectories_figure(panels, "The hands relative to the torso as the tracker saw "
                               "them (sensor frame: x depth, y left, z up)")  # fmt: skip
    return save(strip, strip_path), save(plot, plot_path)


_LIMBS = [JOINT_INDEX[j] for j in ("left_hand", "right_hand", "left_foot", "right_foot")]


def body_gesture_strips(folder: str | Path, seed: int = 0, names=None,
                        size: tuple[int, int] = (120, 160),
                        frames: int = 5) -> list[Path]:  # fmt: skip
    """One PNG per whole-body gesture (``names``, default all of
    :data:`~gesturebot.sim.bodygestures.BODY_GESTURES`) in ``folder``, ``<name>.png``:
    ``frames`` moments of the gesture by the ideal user side by side, ``size`` (width,
    height) px each, seen from in front of the person and to their right (50° off their
    front), at chest height. The gesture itself (after the blend out of the idle pose,
    before the blend back) is cut into ``frames`` equal parts, and each part shows its
    moment farthest from the idle pose (the hands and feet, relative to the torso, summed).
    Returns the paths written."""
    from ..figures import image_figure, save
    from .bodygestures import BLEND_S, BODY_GESTURES
    from .users import SimUser
    from .world import World

    user = SimUser(pause_before_idle=0.0)
    rng = np.random.default_rng(seed)
    width, height = size
    folder = Path(folder)
    written = []
    with World(seed=seed) as world:
        human = world.add_humanoid(user.height, x=_STRIP_X, y=0.0, yaw=math.pi)
        for name in names or BODY_GESTURES:
            perf = user.perform(name, rng)
            script = perf.script(0.0, (_STRIP_X, 0.0, math.pi))
            a, b = perf.segment[0] + BLEND_S, perf.segment[1] - BLEND_S
            inside = np.flatnonzero((perf.times >= a) & (perf.times <= b))
            away = []  # the hands' and feet's distances from where they rest, m
            for t in [0.0, *perf.times[inside]]:
                human.set_angles(perf.at(float(t)))
                p = human.joint_positions()
                limbs = p[_LIMBS] - p[JOINT_INDEX["torso"]]
                away.append(limbs if not away else np.linalg.norm(limbs - away[0], axis=1).sum())
            away = np.array(away[1:])
            tiles = []
            for part in np.array_split(np.arange(len(inside)), frames):
                t = float(perf.times[inside[part[np.argmax(away[part])]]])
                human.set_angles(script(t))
                tiles.append((t - perf.segment[0], world.render_view(eye=(_STRIP_X - 2.2, 2.6, 1.2),
                                               target=(_STRIP_X, 0.0, 0.9), width=width,
                                               height=height, fov_deg=36.0)))  # fmt: skip
            human.set_angles(script(0.0))
            fig = image_figure([(img, f"t = {t:.2f} s") for t, img in tiles],
                               f"{name}: {frames} moments by the ideal user (t from the "
                               "gesture's start)", panel_inches=1.5)  # fmt: skip
            written.append(save(fig, folder / f"{name}.png"))
    return written
