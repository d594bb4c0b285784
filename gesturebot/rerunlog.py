"""A 3-D replay of a run, for rerun's viewer (``rerun-sdk``, the ``viz`` extra).

``gesturebot run SCENARIO --rerun run.rrd`` and ``gesturebot replay BAG --rerun run.rrd``
write what the robot saw and did to an ``.rrd`` file; open it with ``rerun run.rrd`` (the
viewer comes with ``pip install rerun-sdk``). Nothing needs a display: the file is written
headless. Entities (``P`` is ``user_01/`` etc. in a study, empty in a replay):

- ``P world/skeletons/<id>/joints`` and ``…/bones`` — every tracked skeleton at 30 Hz, in
  the world frame (a study) or the sensor frame (a replay: REP 103, x ahead, y left, z
  up, m); joints coloured by confidence (green tracked, amber estimated, red lost);
- ``P world/robot`` — the base's pose (a transform, with its outline and heading under it)
  and ``P world/robot_path``, the path driven so far (a study; a replay has no pose);
- ``P camera/depth`` — the depth image, m, ``depth_hz`` times a second (a study that
  renders);
- ``P world/gesture_window/<id>`` — the hands' paths over each segmented gesture (from
  ``recording_started`` to ``recorded``), shown when the window closes, and
  ``P recognition/recording/<id>``, 1 while a window is open;
- ``P recognition/J/<gesture>`` — each recognition's J per known gesture, as scalars over
  time (the threshold is J = 1), and ``P recognition/answer`` the answer as text;
- ``P events`` — every event of the robot's loop as a text log (warnings for refusals,
  rejections and lost users, errors for errors).

Timeline ``sim_time`` (a duration, s) is the session's own clock: every user of a study
starts at 0 (each is a separate subtree), a replay at the bag's first stamp.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .sensing.skeleton import BONES, JOINT_INDEX, SkeletonFrame

__all__ = ["RerunLog", "merge_recordings", "require_rerun"]

APPLICATION_ID = "gesturebot"
_CONF = {1.0: (40, 220, 60), 0.5: (255, 176, 0), 0.0: (230, 30, 30)}
_WARN = {"refused", "rejected", "user_lost", "timeout", "behaviour_cancelled"}
_HANDS = [JOINT_INDEX["left_hand"], JOINT_INDEX["right_hand"]]
_BONE_IDX = [(JOINT_INDEX[a], JOINT_INDEX[b]) for a, b in BONES]


def require_rerun():
    """The ``rerun`` module, or an ImportError that says how to install it."""
    try:
        import rerun as rr
    except ImportError as exc:
        raise ImportError("--rerun needs rerun-sdk: pip install 'gesturebot[viz]'") from exc
    return rr


class RerunLog:
    """Logs one session into ``path`` (an ``.rrd`` file, written as it goes).

    ``prefix``: the entity subtree (``"user_01"``); ``recording_id``: shared by the parts of
    one study so that :func:`merge_recordings` makes them one recording; ``depth_hz``: depth
    images per second of simulated time (0: none)."""

    def __init__(self, path: str | Path, prefix: str = "", recording_id: str | None = None,
                 depth_hz: float = 1.0) -> None:  # fmt: skip
        rr = require_rerun()
        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix.strip("/") + "/" if prefix else ""
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self.rec.save(str(self.path))
        self.depth_hz = depth_hz
        self._next_depth = -math.inf
        self._path_xy: list[tuple[float, float]] = []
        self._windows: dict[int, list[np.ndarray]] = {}
        self._last_path_log = -math.inf
        self._robot_drawn = False
        self._shown: set[int] = set()

    def _p(self, entity: str) -> str:
        return self.prefix + entity

    def set_time(self, t: float) -> None:
        """Simulated (or the bag's) time, s."""
        self.rec.set_time("sim_time", duration=float(t))

    # -- what the tracker saw ---------------------------------------------------------------
    def skeletons(self, frames: Sequence[SkeletonFrame],
                  to_world: tuple[np.ndarray, np.ndarray] | None = None) -> None:  # fmt: skip
        """Each frame's joints and bones; ``to_world``: the camera's (position (3,) m,
        rotation (3, 3)) in the world, to draw them in the world frame."""
        rr = self.rr
        ids = {f.user_id for f in frames}
        for gone in sorted(self._shown - ids):  # a lost user's skeleton leaves the view
            for part in ("joints", "bones"):
                self.rec.log(self._p(f"world/skeletons/{gone}/{part}"), rr.Clear(recursive=False))
        self._shown = ids
        for f in frames:
            p = np.asarray(f.positions, dtype=np.float64)
            if to_world is not None:
                p = to_world[0] + p @ to_world[1].T
            ok = np.isfinite(p).all(axis=1)
            colours = [_CONF.get(float(c), (0, 0, 0)) for c in f.confidence]
            base = self._p(f"world/skeletons/{f.user_id}")
            self.rec.log(base + "/joints", rr.Points3D(np.where(ok[:, None], p, 0.0),
                                                       colors=colours, radii=0.03))  # fmt: skip
            strips = [p[[a, b]] for a, b in _BONE_IDX if ok[a] and ok[b]]
            self.rec.log(base + "/bones", rr.LineStrips3D(strips, colors=(220, 220, 220),
                                                          radii=0.01))  # fmt: skip
            if f.user_id in self._windows and ok[_HANDS].all():
                self._windows[f.user_id].append(p[_HANDS])

    def depth_due(self, t: float) -> bool:
        """Whether ``depth_hz`` wants a depth image at ``t`` (s): render one only then."""
        return self.depth_hz > 0 and t >= self._next_depth

    def depth(self, t: float, depth: np.ndarray | None) -> None:
        """The depth image (H, W) m, if ``depth_hz`` says one is due at ``t``."""
        if depth is None or self.depth_hz <= 0 or t < self._next_depth:
            return
        self._next_depth = t + 1.0 / self.depth_hz
        mm = np.clip(np.asarray(depth) * 1000.0, 0, 65535).astype(np.uint16)
        self.rec.log(self._p("camera/depth"), self.rr.DepthImage(mm, meter=1000.0))

    # -- what the robot did -----------------------------------------------------------------
    def robot(self, t: float, x: float, y: float, yaw: float) -> None:
        """The base's pose in the world (m, m, rad); its path is logged once a second."""
        rr = self.rr
        turn = rr.RotationAxisAngle(axis=(0, 0, 1), radians=yaw)
        self.rec.log(self._p("world/robot"), rr.Transform3D(translation=(x, y, 0.0), rotation=turn))
        if not self._robot_drawn:  # the TurtleBot 2's outline, static in its own frame
            self.rec.log(self._p("world/robot/base"),
                         rr.Boxes3D(half_sizes=[(0.177, 0.177, 0.2)], centers=[(0, 0, 0.2)],
                                    colors=(90, 90, 90)), static=True)  # fmt: skip
            self.rec.log(self._p("world/robot/heading"),
                         rr.Arrows3D(origins=[(0, 0, 0.42)], vectors=[(0.4, 0, 0)],
                                     colors=(255, 80, 0)), static=True)  # fmt: skip
            self._robot_drawn = True
        if not self._path_xy or math.dist(self._path_xy[-1], (x, y)) > 0.01:
            self._path_xy.append((x, y))
        if t - self._last_path_log >= 1.0 and len(self._path_xy) > 1:
            self._last_path_log = t
            pts = np.column_stack([np.asarray(self._path_xy), np.full(len(self._path_xy), 0.01)])
            self.rec.log(self._p("world/robot_path"), rr.LineStrips3D([pts], colors=(255, 80, 0)))

    def events(self, events: Sequence[Any]) -> None:
        """The loop's :class:`~gesturebot.interaction.controller.Event` s: text, the
        recognitions' J per gesture, the gesture windows."""
        rr = self.rr
        for e in events:
            keys = ("user", "label", "cost", "reason", "frames", "duration")
            fields = {k: getattr(e, k) for k in keys if getattr(e, k) is not None}
            text = e.kind + "".join(f" {k}={v:.3f}" if isinstance(v, float) else f" {k}={v}"
                                    for k, v in fields.items())  # fmt: skip
            level = "ERROR" if e.kind == "error" else "WARN" if e.kind in _WARN else "INFO"
            self.rec.log(self._p("events"), rr.TextLog(text, level=level))
            uid = e.user if e.user is not None else 0
            if e.kind == "recording_started":
                self._windows[uid] = []
                self.rec.log(self._p(f"recognition/recording/{uid}"), rr.Scalars([1.0]))
            elif e.kind in ("recorded", "timeout", "user_lost") and uid in self._windows:
                hands = self._windows.pop(uid)
                self.rec.log(self._p(f"recognition/recording/{uid}"), rr.Scalars([0.0]))
                if len(hands) > 1:
                    h = np.asarray(hands)  # (N, 2, 3)
                    self.rec.log(self._p(f"world/gesture_window/{uid}"),
                                 rr.LineStrips3D([h[:, 0], h[:, 1]], colors=[(0, 160, 255),
                                                 (255, 0, 160)], radii=0.012))  # fmt: skip
            if e.kind in ("recognised", "rejected") and e.costs:
                for g, j in e.costs.items():
                    if j is not None and math.isfinite(j):
                        self.rec.log(self._p(f"recognition/J/{g}"), rr.Scalars([float(j)]))
                answer = e.label if e.kind == "recognised" else "rejected"
                self.rec.log(self._p("recognition/answer"), rr.TextLog(str(answer)))

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        self.rec.disconnect()


def merge_recordings(parts: Sequence[str | Path], path: str | Path, recording_id: str) -> Path:
    """Write the chunks of ``parts`` (each one session's ``.rrd``) as one recording at
    ``path``, then delete the parts."""
    require_rerun()
    from rerun.chunk import LazyChunkStream, RrdReader

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    streams = [RrdReader(str(p)).stream() for p in parts]
    LazyChunkStream.merge(*streams).write_rrd(str(path), application_id=APPLICATION_ID,
                                              recording_id=recording_id)  # fmt: skip
    for p in parts:
        Path(p).unlink(missing_ok=True)
    return path
