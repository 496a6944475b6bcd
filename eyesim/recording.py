"""Trajectories -> Rerun recording (``.rrd``): the eye scene and its time series.

A batch of saccades (:class:`~eyesim.trajectory.Trajectory`) becomes

* a 3-D scene in the head frame (x forward, y left, z up; metres) under ``world/``: the globe
  and its line of sight turning with the eye (``world/eye``: one ``Transform3D`` quaternion per
  step), the goal direction of each saccade (``world/goal``), the three rods at their motor angles
  (``world/rods``), the six strings from rod tip via pulley to insertion coloured by tension
  (``world/strings``) and the fixed pulleys (``world/pulleys``). Positions come from the model's
  site and geom frames: rod-frame points turned by :func:`eyesim.plant.motor_quat`, eye-frame
  points by the eye quaternion, world points fixed.
* time series under ``plots/<group>/<batch>/<name>``: rotation vector ``r_x, r_y, r_z`` (deg,
  axis * angle) and goal ``r_y, r_z``, eye speed (deg/s), motor angles ``u_H, u_R, u_L`` and
  pulses ``p_H, p_R, p_L`` (deg), string tensions (N). One entity holds one quantity of a whole
  batch: each row is one step and carries one value per saccade (one line per saccade).

Timelines: ``time`` (duration, time since saccade onset), ``saccade`` (sequence, index of the
saccade in the file), ``step`` (sequence, logged steps of all saccades one after another, so
playing it replays the batch) and, when given, ``episode`` (sequence; training snapshots).
Scene rows carry all of them; time-series rows (which span the batch) carry ``time`` and
``episode``. Data are sent column-wise (``send_columns``), one chunk per saccade and entity.

Files carry a default blueprint: the 3-D view beside the time-series views.
"""

from __future__ import annotations

import tempfile
import uuid
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from eyesim import rotations
from eyesim.plant import load_model, motor_quat
from eyesim.trajectory import MOTORS, STRINGS, Trajectory

# ----------------------------------------------------------------------------- entity paths
WORLD = "world"
EYE = "world/eye"
GLOBE = "world/eye/globe"
LINE_OF_SIGHT = "world/eye/line_of_sight"
INSERTIONS = "world/eye/insertions"
GOAL = "world/goal"
RODS = "world/rods"
STRINGS_PATH = "world/strings"
PULLEYS = "world/pulleys"
PLOTS = "plots"
#: Time-series groups (one view each) and the names of their entities.
PLOT_GROUPS: dict[str, tuple[str, ...]] = {
    "rotation": ("r_x", "r_y", "r_z", "goal_y", "goal_z"),
    "speed": ("speed",),
    "motors": tuple(f"u_{m}" for m in MOTORS) + tuple(f"p_{m}" for m in MOTORS),
    "tension": STRINGS,
}
PLOT_TITLES: dict[str, str] = {
    "rotation": "eye rotation r (deg, axis*angle)",
    "speed": "eye speed (deg/s)",
    "motors": "motor angle u, pulse p (deg)",
    "tension": "string tension (N)",
}

# ----------------------------------------------------------------------------- timelines
TIME = "time"
SACCADE = "saccade"
STEP = "step"
EPISODE = "episode"

# ----------------------------------------------------------------------------- colours (RGBA)
SERIES_COLORS: dict[str, tuple[int, int, int, int]] = {
    "r_x": (214, 39, 40, 255), "r_y": (44, 160, 44, 255), "r_z": (31, 119, 180, 255),
    "goal_y": (44, 160, 44, 120), "goal_z": (31, 119, 180, 120),
    "speed": (80, 80, 80, 255),
    "u_H": (148, 103, 189, 255), "u_R": (255, 127, 14, 255), "u_L": (23, 190, 207, 255),
    "p_H": (148, 103, 189, 110), "p_R": (255, 127, 14, 110), "p_L": (23, 190, 207, 110),
    "MR": (214, 39, 40, 255), "LR": (255, 152, 150, 255), "SO": (44, 160, 44, 255),
    "IR": (152, 223, 138, 255), "SR": (31, 119, 180, 255), "IO": (174, 199, 232, 255),
}
GLOBE_COLOR = (240, 240, 230, 255)
GAZE_COLOR = (25, 75, 230, 255)
GOAL_COLOR = (230, 160, 20, 255)
ROD_COLOR = (80, 80, 80, 255)
PULLEY_COLOR = (100, 100, 200, 255)
INSERTION_COLOR = (200, 25, 25, 255)


class RecordingPathError(OSError):
    """The recording file cannot be written there; the message names the path and why."""


def check_writable(path: str | Path) -> Path:
    """Make sure an ``.rrd`` file can be written at ``path``; return it as a :class:`Path`.

    Creates missing parent folders, then creates (and removes) a scratch file next to
    ``path``, so the check is a real write, not a permission-bit guess (root ignores those).
    Raises :class:`RecordingPathError` naming ``path`` and the reason.
    """
    path = Path(path)
    if path.is_dir():
        raise RecordingPathError(f"cannot write recording {path}: it is a directory")
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise RecordingPathError(f"cannot write recording {path}: {ancestor} is not a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".rrd-write-check-"):
            pass
        if path.exists():
            with open(path, "ab"):
                pass
    except OSError as exc:
        raise RecordingPathError(
            f"cannot write recording {path}: {exc.strerror or exc}"
        ) from exc
    return path


# ----------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class SceneGeometry:
    """Points of the eye model, each fixed in one frame: world, eye or one rod.

    ``frame[i]`` is ``-1`` for the world, ``0`` for the eye and ``1 + m`` for rod ``m`` of
    MOTORS; ``offset[i]`` is the point in that frame (m) and ``radius[i]`` its drawn size in
    the model (site size, rod capsule radius). Strings and rods are index lists into these
    points.
    """

    names: tuple[str, ...]
    frame: np.ndarray  # (P,) int
    offset: np.ndarray  # (P, 3)
    radius: np.ndarray  # (P,)
    frame_pos: np.ndarray  # (4, 3) origins of eye, rod_H, rod_R, rod_L in the head frame
    frame_quat: np.ndarray  # (4, 4) orientations the joint / motor rotation is applied after
    string_points: tuple[np.ndarray, ...]  # per string of STRINGS: point indices, tip first
    rod_points: tuple[np.ndarray, ...]  # per motor: the rod's two end points
    pulleys: np.ndarray  # (K,) point indices of world-fixed via points
    insertions: np.ndarray  # (6,) point indices, STRINGS order
    globe_radius: float
    line_of_sight: np.ndarray  # (2, 3) eye-frame segment of the gaze geom
    gaze_radius: float  # the gaze capsule's radius
    string_radius: float  # half the strings' drawn width

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SceneGeometry:
        """Read sites, string paths (tendon wraps), rod capsules and the globe from ``model``."""
        eye_body = model.body("eyeball").id
        rod_bodies = [model.body(f"rod_{m}").id for m in MOTORS]
        frame_of_body = {eye_body: 0, **{b: 1 + i for i, b in enumerate(rod_bodies)}, 0: -1}
        bodies = [eye_body, *rod_bodies]
        frame_pos = np.array([model.body_pos[b] for b in bodies], dtype=float)
        # the eye turns by its ball joint after the body's own orientation; a mocap rod's
        # orientation is the motor quaternion itself
        frame_quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(bodies), 1))
        frame_quat[0] = model.body_quat[eye_body]

        names: list[str] = []
        frame: list[int] = []
        offset: list[np.ndarray] = []
        radius: list[float] = []

        def add(name: str, fr: int, off: np.ndarray, size: float) -> int:
            names.append(name)
            frame.append(fr)
            offset.append(np.asarray(off, dtype=float))
            radius.append(float(size))
            return len(names) - 1

        site_index: dict[int, int] = {}
        strings = []
        for s in STRINGS:
            ten = model.tendon(s).id
            adr, num = int(model.tendon_adr[ten]), int(model.tendon_num[ten])
            idx = []
            for w in range(adr, adr + num):
                if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_SITE:
                    raise ValueError(f"string {s}: only site via points are drawn")
                site = int(model.wrap_objid[w])
                if site not in site_index:
                    body = int(model.site_bodyid[site])
                    if body not in frame_of_body:
                        raise ValueError(f"site {model.site(site).name} on an unexpected body")
                    site_index[site] = add(model.site(site).name, frame_of_body[body],
                                           model.site_pos[site], model.site_size[site, 0])
                idx.append(site_index[site])
            strings.append(np.array(idx))

        rods = []
        for m, body in zip(MOTORS, rod_bodies, strict=True):
            capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
            geoms = [
                g for g in range(model.ngeom)
                if model.geom_bodyid[g] == body and model.geom_type[g] == capsule
            ]
            if not geoms:
                raise ValueError(f"rod_{m} has no capsule geom to draw")
            g = geoms[0]
            half = rotations.quat_rotate(model.geom_quat[g], [0.0, 0.0, model.geom_size[g, 1]])
            ends = [model.geom_pos[g] - half, model.geom_pos[g] + half]
            rods.append(np.array([add(f"rod_{m}_{k}", 1 + MOTORS.index(m), e,
                                      model.geom_size[g, 0]) for k, e in enumerate(ends)]))

        frames = np.array(frame)
        in_strings = np.unique(np.concatenate(strings))
        pulleys = in_strings[frames[in_strings] == -1]
        insertions = np.array([s[-1] for s in strings])
        if np.any(frames[insertions] != 0):
            raise ValueError("every string must end on the eyeball")

        globe = model.geom("globe")
        gaze = model.geom("line_of_sight")
        gaze_half = rotations.quat_rotate(gaze.quat, [0.0, 0.0, gaze.size[1]])
        gaze_ends = np.array([gaze.pos - gaze_half, gaze.pos + gaze_half])
        gaze_ends = gaze_ends[np.argsort(np.linalg.norm(gaze_ends, axis=1))]  # centre side first
        return cls(
            names=tuple(names),
            frame=frames,
            offset=np.array(offset),
            radius=np.array(radius),
            frame_pos=frame_pos,
            frame_quat=frame_quat,
            string_points=tuple(strings),
            rod_points=tuple(rods),
            pulleys=pulleys,
            insertions=insertions,
            globe_radius=float(globe.size[0]),
            line_of_sight=gaze_ends,
            gaze_radius=float(gaze.size[0]),
            string_radius=0.5 * float(model.tendon_width[model.tendon(STRINGS[0]).id]),
        )

    def world_points(
        self, quat: np.ndarray, u: np.ndarray, dtype=np.float64, points=None
    ) -> np.ndarray:
        """Head-frame positions (..., P, 3) of all points for eye ``quat`` (..., 4), motors ``u``.

        ``points`` (indices into :attr:`names`) computes only those, in that order.

        Rod-frame points are turned by ``motor_quat(u)``, eye-frame points by ``quat`` (after
        the eye body's own orientation, as MuJoCo composes them), world points stay.
        Coordinate ``i`` of point ``p`` is ``sum_j R_f[i, j] offset_p[j] + origin_f`` for its
        frame ``f``: three gathers of rotation-matrix entries (no BLAS: its threads would
        compete with Rerun's), computed in ``dtype``.
        """
        quat = np.asarray(quat, dtype=float)
        lead = quat.shape[:-1]
        q = np.concatenate([quat[..., None, :], motor_quat(u)], axis=-2)  # (..., F, 4)
        if np.any(self.frame_quat != [1.0, 0.0, 0.0, 0.0]):
            q = rotations.quat_mul(self.frame_quat, q)
        rot = quat_matrix(q.astype(dtype)).reshape(-1, 9 * len(self.frame_pos))
        entry, weight, const = self._linear_map
        if points is not None:  # keep the columns (3 coordinates) of the chosen points
            cols = (3 * np.asarray(points, dtype=np.intp)[:, None] + np.arange(3)).ravel()
            entry, weight, const = entry[:, cols], weight[:, cols], const[cols]
        weight, const = weight.astype(dtype), const.astype(dtype)
        out = np.take(rot, entry[0], axis=1)
        out *= weight[0]
        for j in (1, 2):
            term = np.take(rot, entry[j], axis=1)
            term *= weight[j]
            out += term
        out += const
        n_points = len(self.names) if points is None else len(points)
        return out.reshape(lead + (n_points, 3))

    @cached_property
    def _linear_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Entries ``e[j]`` of vec(R_frames), weights ``w[j]`` and ``c``, all (3, P 3) / (P 3).

        Point coordinates are ``sum_j vec(R)[e[j]] * w[j] + c``.
        """
        n_points = len(self.names)
        entry = np.zeros((3, n_points, 3), dtype=np.intp)
        weight = np.zeros((3, n_points, 3))
        const = np.where(self.frame[:, None] == -1, self.offset, 0.0)
        for p, f in enumerate(self.frame):
            if f < 0:
                continue
            const[p] += self.frame_pos[f]
            for i in range(3):
                for j in range(3):
                    entry[j, p, i] = 9 * f + 3 * i + j
                    weight[j, p, i] = self.offset[p, j]
        return entry.reshape(3, -1), weight.reshape(3, -1), const.reshape(-1)


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (w, x, y, z), in q's precision."""
    q = np.asarray(q)
    q = q if np.issubdtype(q.dtype, np.floating) else q.astype(float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3), dtype=q.dtype)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def goal_direction(goals_deg: np.ndarray) -> np.ndarray:
    """Unit gaze directions (N, 3) of goals ``(r_y, r_z)`` deg (rotation vector (0, r_y, r_z))."""
    goals = np.asarray(goals_deg, dtype=float)
    v = np.concatenate([np.zeros(goals.shape[:-1] + (1,)), np.radians(goals)], axis=-1)
    return rotations.gaze_direction(rotations.rotvec_to_quat(v))


def _pack_rgba(rgba: np.ndarray) -> np.ndarray:
    """RGBA bytes (..., 4) -> Rerun's packed colour 0xRRGGBBAA (uint32)."""
    c = np.asarray(rgba, dtype=np.uint32)
    return (c[..., 0] << 24) | (c[..., 1] << 16) | (c[..., 2] << 8) | c[..., 3]


def colormap_lut(colormap: str = "viridis", levels: int = 256) -> np.ndarray:
    """Packed colours (levels,) of a Matplotlib colormap, low to high."""
    import matplotlib

    return _pack_rgba(matplotlib.colormaps[colormap](np.linspace(0, 1, levels), bytes=True))


def tension_colors(
    tension: np.ndarray, tension_range: tuple[float, float], lut: np.ndarray
) -> np.ndarray:
    """Packed colours of tensions: ``tension_range`` (N) spans the colour table ``lut``."""
    lo, hi = tension_range
    levels = len(lut)
    x = (np.asarray(tension) - lo) * ((levels - 1) / max(hi - lo, np.finfo(float).tiny))
    return lut[np.clip(np.rint(x), 0, levels - 1).astype(np.intp)]


# ----------------------------------------------------------------------------- arrow helpers
_STRIP_TYPE = rr.components.LineStrip3DBatch._ARROW_DATATYPE


def _strips(points: np.ndarray, lengths: np.ndarray) -> rr.components.LineStrip3DBatch:
    """Line strips of all rows: ``points`` (rows, P, 3), each row cut into strips of ``lengths``."""
    rows, p = points.shape[:2]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    offsets = (np.arange(rows)[:, None] * p + starts).ravel()
    offsets = np.append(offsets, rows * p).astype(np.int32)
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
    inner = pa.FixedSizeListArray.from_arrays(flat, type=_STRIP_TYPE.value_type)
    return rr.components.LineStrip3DBatch(
        pa.ListArray.from_arrays(pa.array(offsets), inner, type=_STRIP_TYPE)
    )


def _column(descriptor, batch, per_row: int, rows: int) -> rr.ComponentColumn:
    """A component column of ``rows`` rows holding ``per_row`` instances of ``batch`` each."""
    offsets = np.arange(0, (rows + 1) * per_row, per_row, dtype=np.int32)
    return rr.ComponentColumn(descriptor, batch, offsets=offsets)


def default_blueprint(timeline: str = TIME) -> rrb.Blueprint:
    """The 3-D eye view beside one time-series view per plot group, on ``timeline``."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="eye (head frame)"),
            rrb.Vertical(
                *(
                    rrb.TimeSeriesView(origin=f"{PLOTS}/{g}", name=PLOT_TITLES[g])
                    for g in PLOT_GROUPS
                )
            ),
        ),
        rrb.TimePanel(timeline=timeline),
        collapse_panels=True,
    )


# ----------------------------------------------------------------------------- recorder
class Recorder:
    """An open ``.rrd`` recording to which batches of saccades are appended.

    ``path``: the file (checked with :func:`check_writable` first); ``recording``: log into
    this stream instead of a new one (then ``path`` may be ``None`` and the caller keeps its
    sinks). ``tension_range``: tensions (N) spanning the string colormap; ``None`` takes
    ``(0, max)`` of the first batch and keeps it, so later batches are comparable.
    ``timeline``: the time panel's timeline in the default blueprint. ``goal_length``: how far
    (m) from the centre goal arrows reach (default: the model's line of sight).
    ``wire_radius``: line radius (m) of the globe's wireframe; ``series_width``: plot line width
    (UI points). Other sizes are the model's.
    """

    def __init__(
        self,
        path: str | Path | None,
        *,
        model: mujoco.MjModel | None = None,
        app_id: str = "eyesim",
        recording: rr.RecordingStream | None = None,
        tension_range: tuple[float, float] | None = None,
        colormap: str = "viridis",
        timeline: str = TIME,
        goal_length: float | None = None,
        wire_radius: float = 0.0003,
        series_width: float = 1.0,
    ):
        if path is None and recording is None:
            raise ValueError("give a path to write or a recording stream to log into")
        self.path = check_writable(path) if path is not None else None
        self.geometry = SceneGeometry.from_model(model if model is not None else load_model())
        self.tension_range = tension_range
        self.colormap = colormap
        self._lut = colormap_lut(colormap)
        self.wire_radius = float(wire_radius)
        self.series_width = float(series_width)
        self.goal_length = (
            float(goal_length) if goal_length is not None
            else float(np.linalg.norm(self.geometry.line_of_sight[1]))
        )
        self._own = recording is None
        self.rec = recording if recording is not None else rr.RecordingStream(
            app_id, recording_id=uuid.uuid4()
        )
        blueprint = default_blueprint(timeline)
        if self.path is not None:
            try:
                self.rec.save(self.path, default_blueprint=blueprint)
            except Exception as exc:  # rerun reports sink failures as RuntimeError
                raise RecordingPathError(f"cannot write recording {self.path}: {exc}") from exc
        else:
            self.rec.send_blueprint(blueprint)
        self.n_saccades = 0
        self.n_steps = 0
        self.n_batches = 0
        self._labels: set[str] = set()
        self._closed = False
        self._log_static()

    # ------------------------------------------------------------------ static scene
    def _log_static(self) -> None:
        g, rec = self.geometry, self.rec
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            GLOBE,
            rr.Ellipsoids3D(
                half_sizes=[[g.globe_radius] * 3], colors=[GLOBE_COLOR],
                fill_mode=rr.components.FillMode.DenseWireframe, line_radii=self.wire_radius,
            ),
            static=True,
        )
        rec.log(LINE_OF_SIGHT, rr.LineStrips3D([g.line_of_sight], colors=[GAZE_COLOR],
                                               radii=g.gaze_radius), static=True)
        ins = g.insertions
        rec.log(INSERTIONS, rr.Points3D(g.offset[ins], colors=[INSERTION_COLOR],
                                        radii=g.radius[ins], labels=[g.names[i] for i in ins]),
                static=True)
        pul = g.pulleys
        rec.log(PULLEYS, rr.Points3D(g.offset[pul], colors=[PULLEY_COLOR], radii=g.radius[pul],
                                     labels=[g.names[i] for i in pul]), static=True)
        rec.log(STRINGS_PATH, rr.LineStrips3D.from_fields(labels=list(STRINGS),
                                                          radii=g.string_radius), static=True)
        rec.log(RODS, rr.LineStrips3D.from_fields(
            labels=[f"rod_{m}" for m in MOTORS], colors=[ROD_COLOR],
            radii=[g.radius[r[0]] for r in g.rod_points]), static=True)
        rec.log(GOAL, rr.Arrows3D.from_fields(colors=[GOAL_COLOR], radii=g.gaze_radius),
                static=True)

    # ------------------------------------------------------------------ batches
    def log(
        self,
        traj: Trajectory,
        goals_deg: np.ndarray | None = None,
        pulses: np.ndarray | None = None,
        *,
        episode: int | None = None,
        every: int = 1,
        label: str | None = None,
    ) -> str:
        """Append a batch: ``traj``, goals ``(N, 2)`` deg (r_y, r_z), pulses ``(N, T+1, 3)`` rad.

        Logs every ``every``-th step (0, every, 2 every, ...). ``episode`` adds the
        ``episode`` timeline to every row of this batch. ``label`` names the batch's
        time-series entities (default ``episode_<e>`` or ``batch_<b>``). Returns the label.
        """
        if self._closed:
            raise RuntimeError("the recorder is closed")
        every = _check_every(every)
        n, steps_total = traj.quat.shape[:2]
        if goals_deg is not None:
            goals_deg = np.asarray(goals_deg, dtype=float)
            if goals_deg.shape != (n, 2):
                raise ValueError(f"goals_deg must have shape ({n}, 2), got {goals_deg.shape}")
        if pulses is not None:
            pulses = np.asarray(pulses, dtype=float)
            if pulses.shape != traj.u.shape:
                raise ValueError(f"pulses must have shape {traj.u.shape}, got {pulses.shape}")
        if episode is not None:
            episode = int(episode)
        if self.tension_range is None:
            top = float(np.max(traj.tension)) if traj.tension.size else 0.0
            self.tension_range = (0.0, top if top > 0 else 1.0)

        k = slice(0, steps_total, every)  # basic slicing: views, no copies
        rows = len(range(0, steps_total, every))
        t = np.asarray(traj.t, dtype=float)[k]
        if label is None:
            label = f"episode_{episode}" if episode is not None else f"batch_{self.n_batches}"
        if label in self._labels:
            label = f"{label}_{self.n_batches}"
        self._labels.add(label)
        first = self.n_saccades
        ep = [] if episode is None else [rr.TimeColumn(EPISODE, sequence=np.full(rows, episode))]

        series = self._log_scene(traj, k, rr.TimeColumn(TIME, duration=t), ep, first)
        if pulses is not None:
            for m, name in enumerate(MOTORS):
                series[f"p_{name}"] = np.degrees(pulses[:, k, m].T)
        index = [rr.TimeColumn(TIME, duration=t), *ep]
        for group, names in PLOT_GROUPS.items():
            for name in names:
                if name in series:
                    self._send_series(f"{PLOTS}/{group}/{label}/{name}", series[name], index,
                                      first)
        if goals_deg is not None:
            self._log_goals(goals_deg, t, rows, episode, label, first)

        self.n_saccades += n
        self.n_steps += n * rows
        self.n_batches += 1
        return label

    def _log_scene(self, traj, k, time_col, ep, first) -> dict[str, np.ndarray]:
        """Eye transform, strings and rods, one chunk per saccade and entity.

        Works a saccade at a time (its arrays stay in cache, which beats whole-batch numpy
        here) and returns the time series (rows, N) it derives on the way.
        """
        g, rec = self.geometry, self.rec
        n = traj.n
        rows = len(np.asarray(traj.t)[k])
        string_idx = np.concatenate(g.string_points)
        string_len = np.array([len(s) for s in g.string_points])
        rod_idx = np.concatenate(g.rod_points)
        rod_len = np.array([len(r) for r in g.rod_points])
        drawn = np.concatenate([string_idx, rod_idx])  # string points, then rod points
        n_str = len(string_idx)
        eye_rest = g.frame_quat[0]
        turned = np.any(eye_rest != [1.0, 0.0, 0.0, 0.0])
        moved = np.any(g.frame_pos[0] != 0.0)
        d_quat = rr.Transform3D.descriptor_quaternion()
        d_strips = rr.LineStrips3D.descriptor_strips()
        d_colors = rr.LineStrips3D.descriptor_colors()
        rotvec = np.empty((n, rows, 3))
        speed = np.empty((n, rows))
        for i in range(n):
            index = [
                time_col,
                rr.TimeColumn(SACCADE, sequence=np.full(rows, first + i)),
                rr.TimeColumn(STEP, sequence=self.n_steps + i * rows + np.arange(rows)),
                *ep,
            ]
            quat = traj.quat[i, k]
            rotvec[i] = rotations.quat_to_rotvec(quat)
            speed[i] = np.linalg.norm(traj.omega[i, k], axis=-1)
            eye_q = rotations.quat_mul(eye_rest, quat) if turned else quat
            columns = [_column(d_quat, rr.components.RotationQuatBatch(
                eye_q[:, [1, 2, 3, 0]].astype(np.float32)), 1, rows)]
            if moved:
                columns += rr.Transform3D.columns(translation=np.tile(g.frame_pos[0], (rows, 1)))
            rec.send_columns(EYE, indexes=index, columns=columns)

            pts = g.world_points(quat, traj.u[i, k], dtype=np.float32, points=drawn)
            colors = tension_colors(traj.tension[i, k], self.tension_range, self._lut)
            rec.send_columns(STRINGS_PATH, indexes=index, columns=[
                _column(d_strips, _strips(pts[:, :n_str], string_len), len(string_len), rows),
                _column(d_colors, rr.components.ColorBatch(pa.array(colors.reshape(-1))),
                        len(string_len), rows),
            ])
            rec.send_columns(RODS, indexes=index, columns=[
                _column(d_strips, _strips(pts[:, n_str:], rod_len), len(rod_len), rows),
            ])

        series = {f"r_{a}": np.degrees(rotvec[..., c].T) for c, a in enumerate("xyz")}
        series["speed"] = np.degrees(speed.T)
        for m, name in enumerate(MOTORS):
            series[f"u_{name}"] = np.degrees(traj.u[:, k, m].T)
        for s, name in enumerate(STRINGS):
            series[name] = np.ascontiguousarray(traj.tension[:, k, s].T)
        return series

    def _log_goals(self, goals_deg, t, rows, episode, label, first) -> None:
        """Goal arrows (one per saccade, at its first step) and goal lines in the rotation plot."""
        n = goals_deg.shape[0]
        d = goal_direction(goals_deg)
        r = self.geometry.globe_radius
        index = [
            rr.TimeColumn(TIME, duration=np.full(n, t[0])),
            rr.TimeColumn(SACCADE, sequence=first + np.arange(n)),
            rr.TimeColumn(STEP, sequence=self.n_steps + np.arange(n) * rows),
        ]
        if episode is not None:
            index.append(rr.TimeColumn(EPISODE, sequence=np.full(n, episode)))
        self.rec.send_columns(
            GOAL, indexes=index,
            columns=rr.Arrows3D.columns(origins=r * d, vectors=(self.goal_length - r) * d),
        )
        ends = [rr.TimeColumn(TIME, duration=[t[0], t[-1]])]
        if episode is not None:
            ends.append(rr.TimeColumn(EPISODE, sequence=[episode, episode]))
        for c, name in enumerate(("goal_y", "goal_z")):
            self._send_series(f"{PLOTS}/rotation/{label}/{name}",
                              np.tile(goals_deg[:, c], (2, 1)), ends, first)

    def _send_series(self, path, values, index, first) -> None:
        """One entity: row ``k`` of ``values`` (rows, N) holds step k of every saccade."""
        rows, n = values.shape
        name = path.rsplit("/", 1)[-1]
        self.rec.log(
            path,
            rr.SeriesLines(colors=[SERIES_COLORS[name]], widths=self.series_width,
                           names=[f"{name} #{first + i}" for i in range(n)]),
            static=True,
        )
        flat = pa.array(np.ascontiguousarray(values, dtype=float).reshape(-1))
        self.rec.send_columns(path, indexes=index, columns=[
            _column(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(flat), n, rows)
        ])

    # ------------------------------------------------------------------ closing
    def flush(self) -> None:
        """Push everything logged so far to the file."""
        self.rec.flush()

    def close(self) -> None:
        """Flush and, for a stream this recorder opened, finish the file (idempotent)."""
        if self._closed:
            return
        self.rec.flush()
        if self._own:
            self.rec.disconnect()
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_every(every) -> int:
    if int(every) != every or every < 1:
        raise ValueError(f"every must be a positive integer, got {every}")
    return int(every)


def record_saccades(
    path: str | Path | None,
    traj: Trajectory,
    goals_deg: np.ndarray | None = None,
    pulses: np.ndarray | None = None,
    *,
    model: mujoco.MjModel | None = None,
    app_id: str = "eyesim",
    episode: int | None = None,
    recording: rr.RecordingStream | None = None,
    every: int = 1,
    **recorder_options,
) -> Path | None:
    """Write one batch of saccades to the ``.rrd`` file ``path`` (see module doc); return it.

    ``goals_deg`` (N, 2) deg (r_y, r_z goal, axis * angle); ``pulses`` (N, T+1, 3) rad;
    ``every``: log every k-th step; ``recording``: log into this stream (``path`` may be
    ``None``). Further keywords go to :class:`Recorder`.
    """
    _check_every(every)  # before the file is created
    with Recorder(path, model=model, app_id=app_id, recording=recording,
                  **recorder_options) as recorder:
        recorder.log(traj, goals_deg, pulses, episode=episode, every=every)
    return recorder.path


__all__ = [
    "RecordingPathError",
    "Recorder",
    "SceneGeometry",
    "check_writable",
    "colormap_lut",
    "default_blueprint",
    "goal_direction",
    "quat_matrix",
    "record_saccades",
    "tension_colors",
]
