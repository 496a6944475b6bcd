"""Trajectories -> Rerun recording (``.rrd`` file or live viewer): eye scene and time series.

A batch of saccades (:class:`~eyesim.trajectory.Trajectory`) becomes

* a 3-D scene in the head frame (x forward, y left, z up; metres) under ``world/``: the globe
  and its line of sight turning with the eye (``world/eye``: one ``Transform3D`` quaternion per
  step), the goal direction of each saccade (``world/goal``), the three rods at their motor angles
  (``world/rods``), the six strings from rod tip via pulley to insertion coloured by tension
  (``world/strings``) and the fixed pulleys (``world/pulleys``). Positions come from the model's
  site and geom frames: rod-frame points turned by :func:`eyesim.plant.motor_quat`, eye-frame
  points by the eye quaternion, world points fixed.
* the chain's time series under ``chain/<group>/...``, one value per row on the ``chain``
  timeline only: eye rotation ``r_x, r_y, r_z`` and goal (deg, axis * angle), eye speed
  (deg/s), motor angles and pulses (deg), string tensions (N).
* the per-saccade overlay under ``plots/<group>/<batch>/<name>`` (same quantities): one entity
  holds one quantity of a whole batch, each row is one step (``time``) and carries one value per
  saccade (one line per saccade).
* the main sequence under ``main_sequence/``: peak speed against amplitude of every saccade, a
  marker on the current one, and the human band of docs/reference/human.md, drawn as a 2-D plot (x:
  amplitude in deg, y: peak speed in deg/s times :data:`SPEED_SCALE`, up).
* with :meth:`Recorder.log_curve`, the learning curve under ``curve/<group>/<name>`` on the
  ``episode`` timeline (one row per evaluation, the columns of ``metrics.csv``).

Timelines: ``chain`` (duration: saccade ``k`` of the file at ``k * horizon + t``, horizon =
the saccade's duration plus one step, so playing it shows the saccades one after another;
scene, chain plots, goals, main-sequence marker), ``saccade`` (index in the file; the scene
and goals), ``time`` (time since onset; the overlay only, where every saccade has its own
line) and, when given, ``episode`` (training snapshots; every row of that batch, and the
learning curve). Data are sent column-wise (``send_columns``), one chunk per saccade and
entity for the scene and the chain.

Files carry a default blueprint (:func:`default_blueprint`, :func:`training_blueprint`): the
chain tab (3-D eye framed on the whole plant, main sequence, scrolling chain plots) on the
``chain`` timeline, and the per-saccade overlay tab.
"""

from __future__ import annotations

import sys
import tempfile
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401 (pa.compute)
import rerun as rr
import rerun.blueprint as rrb

from eyesim import rotations
from eyesim.analysis import HUMAN_BAND, main_sequence
from eyesim.atomic import move_atomic
from eyesim.plant import PlantDescription, describe, load_model
from eyesim.testsets import FIG7_GOALS
from eyesim.trajectory import Trajectory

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
GOAL_MARKER = "world/goal/marker"
MAIN_SEQUENCE = "main_sequence"
CURVE = "curve"
FIG7 = "fig7"
#: Per-saccade overlay groups (one view each, timeline ``time``) and their entities' names:
#: the quantities of the main sequence. The chain plots hold these and the motors, tensions.
PLOT_GROUPS: dict[str, tuple[str, ...]] = {
    "rotation": ("r_x", "r_y", "r_z", "goal_y", "goal_z"),
    "speed": ("speed",),
}
PLOT_TITLES: dict[str, str] = {
    "rotation": "eye rotation r (deg, axis*angle)",
    "speed": "eye speed (deg/s)",
    "motors": "motor angle u, pulse p (deg)",
    "tension": "string tension (N)",
}


def chain_lines(motors: Sequence[str], strings: Sequence[str]) -> tuple[str, ...]:
    """Chain time series (timeline ``chain``, one row per logged step): the values of one row
    of ``chain/plant`` (pulses NaN when not given) for a plant's motors and strings."""
    return ("r_x", "r_y", "r_z", "speed", *(f"u_{m}" for m in motors),
            *(f"p_{m}" for m in motors), *strings)


def chain_views(motors: Sequence[str], strings: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """The chain views and the series each shows (the goal, ``chain/goal``, is drawn with the
    rotation)."""
    return {"rotation": ("r_x", "r_y", "r_z"), "speed": ("speed",),
            "motors": tuple(f"{x}_{m}" for x in "up" for m in motors),
            "tension": tuple(strings)}
CHAIN_ROOT = "chain"
CHAIN_GOAL = "chain/goal"


def chain_entity(group: str) -> str:
    """The chain entity of one view group (:func:`chain_views`): ``chain/<group>``."""
    return f"{CHAIN_ROOT}/{group}"


#: Learning-curve groups: entity name -> (view title, the metrics.csv columns it holds), one
#: view each; other numeric columns go to ``other``. The five costs of eq. 7 span four
#: decades (energy 1e3-1e4, the others below 1), so each has its own plot.
CURVE_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "reward": ("reward (eq. 7): test set, training batch", ("reward", "train_reward")),
    "cost_accuracy": ("accuracy cost (eq. 7)", ("cost_accuracy",)),
    "cost_energy": ("energy cost (eq. 7)", ("cost_energy",)),
    "cost_duration": ("duration cost (eq. 7)", ("cost_duration",)),
    "cost_force": ("force cost (eq. 7)", ("cost_force",)),
    "cost_overshoot": ("overshoot cost (eq. 7)", ("cost_overshoot",)),
    "accuracy": ("accuracy error (deg)", ("accuracy_error_deg",)),
    "overshoot": ("overshoot (%)", ("overshoot_pct",)),
    "settling": ("95 % settling time (s)", ("settling_time_s",)),
    "alpha": ("entropy temperature alpha", ("alpha",)),
    "losses": ("SAC losses", ("critic_loss", "actor_loss")),
    "updates": ("gradient updates", ("updates",)),
    "wall": ("wall time (s)", ("wall_s",)),
}
#: Main-sequence plot: plot units per deg/s on the y axis (x: 1 unit per deg).
SPEED_SCALE = 0.1
MS_AMPLITUDE_MAX = 70.0  # deg, x extent of the axes
MS_SPEED_MAX = 800.0  # deg/s, y extent of the axes
#: Fig. 7 grid (``fig7/``): one column per goal, rows r_z then r_y (the paper's panels);
#: a cell is ``FIG7_CELL`` plot units (x: the saccade's duration, y: 1.25 x the goal), cells
#: ``FIG7_GAP`` apart.
FIG7_ROWS: tuple[tuple[str, int], ...] = (("r_z", 2), ("r_y", 1))
FIG7_CELL = (60.0, 40.0)
FIG7_GAP = (16.0, 22.0)
#: Stage colours (untrained to trained): this colormap from 0 to STAGE_TOP, as eyesim.figures.
STAGE_COLORMAP, STAGE_TOP = "viridis", 0.9

#: The recording property (``rr.send_property``) holding what a resumed recorder needs back.
PROPERTY = "eyesim"
PROPERTIES_ENTITY = f"__properties/{PROPERTY}"

# ----------------------------------------------------------------------------- timelines
TIME = "time"
CHAIN = "chain"
SACCADE = "saccade"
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
_PALETTE = ((148, 103, 189), (255, 127, 14), (23, 190, 207), (214, 39, 40), (44, 160, 44),
            (31, 119, 180), (140, 86, 75), (227, 119, 194), (188, 189, 34), (127, 127, 127))


def series_color(name: str) -> tuple[int, int, int, int]:
    """The colour of a chain series: eye3's fixed ones, else one of a palette chosen by the
    motor's or string's name (a pulse ``p_X`` as its motor ``u_X``, paler)."""
    if name in SERIES_COLORS:
        return SERIES_COLORS[name]
    base = name[2:] if name[:2] in ("u_", "p_") else name
    rgb = _PALETTE[sum(map(ord, base)) % len(_PALETTE)]
    return (*rgb, 110 if name.startswith("p_") else 255)


GLOBE_COLOR = (240, 240, 230, 255)
GAZE_COLOR = (25, 75, 230, 255)
GOAL_COLOR = (230, 160, 20, 255)
ROD_COLOR = (80, 80, 80, 255)
PULLEY_COLOR = (100, 100, 200, 255)
INSERTION_COLOR = (200, 25, 25, 255)
BAND_COLOR = (218, 218, 218, 255)
BAND_EDGE_COLOR = (120, 120, 120, 255)
AXIS_COLOR = (90, 90, 90, 255)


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

    ``frame[i]`` is ``-1`` for the world, ``0`` for the eye and ``1 + m`` for motor body ``m``
    of the plant description; ``offset[i]`` is the point in that frame (m) and ``radius[i]``
    its drawn size in the model (site size, rod capsule radius). Strings and rods are index
    lists into these points. A string's drawn path runs through its sites (a wrap around a
    geom is drawn straight between the sites either side of it).
    """

    plant: PlantDescription
    names: tuple[str, ...]
    frame: np.ndarray  # (P,) int
    offset: np.ndarray  # (P, 3)
    radius: np.ndarray  # (P,)
    frame_pos: np.ndarray  # (1 + M, 3) origins of the eye and the motor bodies at rest
    frame_quat: np.ndarray  # (1 + M, 4) orientations the joint rotation is applied after
    string_points: tuple[np.ndarray, ...]  # per string of the plant: point indices, tip first
    rod_points: tuple[np.ndarray, ...]  # per motor with a capsule: the rod's two end points
    rod_motors: tuple[str, ...]  # the motors of rod_points
    pulleys: np.ndarray  # (K,) point indices of world-fixed via points
    insertions: np.ndarray  # (S,) point indices, in the plant's string order
    globe_radius: float
    line_of_sight: np.ndarray  # (2, 3) eye-frame segment of the gaze geom
    gaze_radius: float  # the gaze capsule's radius
    string_radius: float  # half the strings' drawn width

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SceneGeometry:
        """Read sites, string paths (tendon wraps), rod capsules and the globe from ``model``."""
        plant = describe(model)
        eye_body = model.body("eyeball").id
        rod_bodies = [model.body(m.body).id for m in plant.motors]
        frame_of_body = {eye_body: 0, **{b: 1 + i for i, b in enumerate(rod_bodies)}, 0: -1}
        bodies = [eye_body, *rod_bodies]
        frame_pos = np.array([model.body_pos[b] for b in bodies], dtype=float)
        # the eye turns by its ball joint after the body's own orientation; a motor body's
        # orientation is its mocap quaternion itself (PlantDescription.motor_frames)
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
        for s in plant.strings:
            ten = model.tendon(s).id
            adr, num = int(model.tendon_adr[ten]), int(model.tendon_num[ten])
            idx = []
            for w in range(adr, adr + num):
                if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_SITE:
                    continue  # a wrapping geom (or pulley): drawn straight between sites
                site = int(model.wrap_objid[w])
                if site not in site_index:
                    body = int(model.site_bodyid[site])
                    if body not in frame_of_body:
                        raise ValueError(f"site {model.site(site).name} on an unexpected body")
                    site_index[site] = add(model.site(site).name, frame_of_body[body],
                                           model.site_pos[site], model.site_size[site, 0])
                idx.append(site_index[site])
            strings.append(np.array(idx))

        rods, rod_motors = [], []
        for i, (m, body) in enumerate(zip(plant.motor_names, rod_bodies, strict=True)):
            capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
            geoms = [
                g for g in range(model.ngeom)
                if model.geom_bodyid[g] == body and model.geom_type[g] == capsule
            ]
            if not geoms:  # a motor without a capsule (e.g. a spindle) is not drawn as a rod
                continue
            g = geoms[0]
            half = rotations.quat_rotate(model.geom_quat[g], [0.0, 0.0, model.geom_size[g, 1]])
            ends = [model.geom_pos[g] - half, model.geom_pos[g] + half]
            rods.append(np.array([add(f"rod_{m}_{k}", 1 + i, e,
                                      model.geom_size[g, 0]) for k, e in enumerate(ends)]))
            rod_motors.append(m)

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
            plant=plant,
            names=tuple(names),
            frame=frames,
            offset=np.array(offset),
            radius=np.array(radius),
            frame_pos=frame_pos,
            frame_quat=frame_quat,
            string_points=tuple(strings),
            rod_points=tuple(rods),
            rod_motors=tuple(rod_motors),
            pulleys=pulleys,
            insertions=insertions,
            globe_radius=float(globe.size[0]),
            line_of_sight=gaze_ends,
            gaze_radius=float(gaze.size[0]),
            string_radius=0.5 * float(model.tendon_width[plant.tendon_ids[0]]),
        )

    @property
    def chain_lines(self) -> tuple[str, ...]:
        return chain_lines(self.plant.motor_names, self.plant.strings)

    @property
    def chain_views(self) -> dict[str, tuple[str, ...]]:
        return chain_views(self.plant.motor_names, self.plant.strings)

    def world_points(
        self, quat: np.ndarray, u: np.ndarray, dtype=np.float64, points=None
    ) -> np.ndarray:
        """Head-frame positions (..., P, 3) of all points for eye ``quat`` (..., 4), motors ``u``.

        ``points`` (indices into :attr:`names`) computes only those, in that order.

        Motor-frame points are turned (and, for a linear motor, moved) with their motor
        (:meth:`PlantDescription.motor_frames`), eye-frame points by ``quat`` (after
        the eye body's own orientation, as MuJoCo composes them), world points stay.
        Coordinate ``i`` of point ``p`` is ``sum_j R_f[i, j] offset_p[j] + origin_f`` for its
        frame ``f``: three gathers of rotation-matrix entries (no BLAS: its threads would
        compete with Rerun's), computed in ``dtype``.
        """
        quat = np.asarray(quat, dtype=float)
        lead = quat.shape[:-1]
        motor_q, shift = self.plant.motor_frames(u)
        q = np.concatenate([quat[..., None, :], motor_q], axis=-2)  # (..., F, 4)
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
        out = out.reshape(lead + (n_points, 3))
        if shift is not None:  # linear motors: their points move with the motor
            frame = self.frame if points is None else self.frame[np.asarray(points)]
            on = frame >= 1
            out[..., on, :] += shift[..., frame[on] - 1, :].astype(dtype)
        return out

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


def scene_framing(geometry: SceneGeometry, margin: float = 0.9) -> rrb.EyeControls3D:
    """A 3-D camera (orbit) that frames globe, rods and pulleys from the front-left, above.

    The target is the centre of the points' bounding box at rest (with the goal's reach in
    front); the distance fits the box's bounding sphere, times ``margin``, into a 60 deg field
    (the sphere is loose: the points lie near two planes).
    """
    pts = geometry.world_points(np.array([1.0, 0.0, 0.0, 0.0]), geometry.plant.primary_u)
    reach = float(np.linalg.norm(geometry.line_of_sight[1]))
    pts = np.vstack([pts, [[reach, 0.0, 0.0]], geometry.globe_radius * np.eye(3),
                     -geometry.globe_radius * np.eye(3)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = margin * 0.5 * float(np.linalg.norm(hi - lo))
    view = np.array([0.75, 0.55, 0.38])
    view /= np.linalg.norm(view)
    distance = radius / np.tan(np.radians(30.0))
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + distance * view,
                             look_target=centre, eye_up=[0.0, 0.0, 1.0])


def _scene_view(geometry: SceneGeometry, name: str, margin: float = 0.9) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(origin=WORLD, name=name,
                             eye_controls=scene_framing(geometry, margin))


def _main_sequence_view(name: str) -> rrb.Spatial2DView:
    pad = 12.0
    return rrb.Spatial2DView(
        origin=MAIN_SEQUENCE, name=name,
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-pad, MS_AMPLITUDE_MAX + 4.0],
            y_range=[-SPEED_SCALE * MS_SPEED_MAX - 14.0, pad]),
    )


def _fig7_view(name: str) -> rrb.Spatial2DView:
    """The Fig. 7 grid: every evaluation up to the time cursor, the one under it on top."""
    width = len(FIG7_GOALS) * (FIG7_CELL[0] + FIG7_GAP[0])
    height = len(FIG7_ROWS) * (FIG7_CELL[1] + FIG7_GAP[1])
    return rrb.Spatial2DView(
        origin=FIG7, name=name,
        visual_bounds=rrb.VisualBounds2D(x_range=[-14.0, width], y_range=[-12.0, height + 18.0]),
        time_ranges=rrb.VisibleTimeRange(EPISODE, start=rrb.TimeRangeBoundary.infinite(),
                                         end=rrb.TimeRangeBoundary.cursor_relative(seq=0)),
    )


def whole_run(episodes: int | None) -> rrb.TimeAxis:
    """The learning curve's x axis: episodes 0 to ``episodes`` (the run's budget), or the
    whole timeline when the budget is not known."""
    if episodes is None:
        ends = rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.infinite()
    else:
        ends = (rrb.TimeRangeBoundary.absolute(seq=0),
                rrb.TimeRangeBoundary.absolute(seq=int(episodes)))
    return rrb.TimeAxis(view_range=rrb.TimeRange(start=ends[0], end=ends[1]))


def _chain_tab(geometry: SceneGeometry, window_s: float, name: str) -> rrb.Horizontal:
    """3-D eye and main sequence beside the chain plots, which scroll with the time cursor.

    Each plot has its own entity (``chain/<group>``), so its legend lists only its lines.
    """
    window = rrb.VisibleTimeRange(
        CHAIN,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-float(window_s)),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.1 * float(window_s)),
    )
    return rrb.Horizontal(
        rrb.Vertical(
            _scene_view(geometry, "eye (head frame)"),
            _main_sequence_view("main sequence: the current saccade"),
            row_shares=[3, 2],
        ),
        rrb.Vertical(*(
            rrb.TimeSeriesView(
                origin=chain_entity(g), name=f"chain: {PLOT_TITLES[g]}", time_ranges=window,
                contents=[chain_entity(g), CHAIN_GOAL] if g == "rotation" else chain_entity(g),
                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop),
            )
            for g in geometry.chain_views
        )),
        column_shares=[1, 1],
        name=name,
    )


def _overlay_tab(name: str) -> rrb.Horizontal:
    """Every saccade from its onset (timeline ``time``), one line each, and the main sequence.

    No legend: it would list one entry per saccade; the view titles name the quantities.
    """
    return rrb.Horizontal(
        rrb.Vertical(*(
            rrb.TimeSeriesView(origin=f"{PLOTS}/{g}", name=f"overlay: {PLOT_TITLES[g]}",
                               plot_legend=rrb.PlotLegend(visible=False))
            for g in PLOT_GROUPS
        )),
        _main_sequence_view("main sequence: peak speed against amplitude, human band"),
        name=name,
    )


CHAIN_TAB = "chain (timeline chain: press play)"
OVERLAY_TAB = "per-saccade overlay (timeline time)"
CURVE_TAB = "learning curve and Fig. 7 (timeline episode)"
FINAL_CHAIN_TAB = "final chain (pick timeline chain)"
FINAL_OVERLAY_TAB = "overlay (pick timeline time)"
#: Seconds a played ``episode`` timeline takes for the whole run (time panel's fps).
EPISODE_PLAY_S = 20.0


def default_blueprint(
    geometry: SceneGeometry | None = None,
    timeline: str = CHAIN,
    *,
    window_s: float = 3.0,
    playback_speed: float = 0.25,
) -> rrb.Blueprint:
    """Tabs: the chain as a movie (default, on ``timeline``) and the per-saccade overlay.

    ``window_s``: seconds of chain the scrolling plots show before the cursor;
    ``playback_speed``: the time panel's speed (saccades last tens of ms). Looping over the
    whole timeline makes the viewer start playing at its first time, not follow the end.
    """
    geometry = geometry if geometry is not None else SceneGeometry.from_model(load_model())
    return rrb.Blueprint(
        rrb.Tabs(_chain_tab(geometry, window_s, CHAIN_TAB), _overlay_tab(OVERLAY_TAB),
                 active_tab=0 if timeline == CHAIN else 1),
        rrb.TimePanel(timeline=timeline, state="collapsed", playback_speed=playback_speed,
                      loop_mode="all"),
        collapse_panels=True,
    )


def training_blueprint(
    geometry: SceneGeometry | None = None,
    *,
    episodes: int | None = None,
    window_s: float = 3.0,
    playback_speed: float = 0.25,
) -> rrb.Blueprint:
    """Tabs: the learning curve on ``episode`` (default) with Fig. 7 and the main sequence of
    every evaluation, the final chain and the per-saccade overlay.

    ``episodes``: the run's budget; the curve's x axes span 0 to it, and playing the
    ``episode`` timeline goes through the run in :data:`EPISODE_PLAY_S` s. A Rerun view
    plots against the time panel's one timeline (Rerun has no per-view timeline), so the
    other tabs need the timeline their name gives.
    """
    geometry = geometry if geometry is not None else SceneGeometry.from_model(load_model())
    axis = whole_run(episodes)
    curve = rrb.Horizontal(
        rrb.Grid(*(
            rrb.TimeSeriesView(origin=f"{CURVE}/{g}", name=title, axis_x=axis,
                               plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightBottom))
            for g, (title, _) in CURVE_GROUPS.items()
        ), grid_columns=3),
        rrb.Vertical(
            _fig7_view("Fig. 7: r_z, r_y (deg) against time, evaluations up to the cursor"),
            _main_sequence_view("main sequence of each evaluation (colour: episode)"),
            row_shares=[3, 2],
        ),
        column_shares=[3, 2],
        name=CURVE_TAB,
    )
    fps = None if not episodes else float(episodes) / (EPISODE_PLAY_S * playback_speed)
    return rrb.Blueprint(
        rrb.Tabs(curve, _chain_tab(geometry, window_s, FINAL_CHAIN_TAB),
                 _overlay_tab(FINAL_OVERLAY_TAB), active_tab=0),
        rrb.TimePanel(timeline=EPISODE, state="collapsed", playback_speed=playback_speed,
                      fps=fps, loop_mode="all"),
        collapse_panels=True,
    )


# ----------------------------------------------------------------------------- recorder
def partial_path(path: str | Path) -> Path:
    """Where a recording is written until it is complete (then renamed to ``path``)."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def _resume_path(path: Path) -> Path:
    """An interrupted run's recording, moved aside while a resumed run copies from it."""
    return path.with_name(path.name + ".resume")


class Recorder:
    """An open recording (``.rrd`` file and/or live sinks) to which batches are appended.

    ``path``: the file (checked with :func:`check_writable` first); it is written to
    :func:`partial_path` and renamed to ``path`` by :meth:`close`, so a file at ``path`` is
    always complete. ``sinks``: further Rerun sinks that get the same data (``rr.GrpcSink``
    to a viewer, ``rr.GrpcServerSink`` for a browser; see :mod:`eyesim.live`);
    ``recording``: log into this stream instead of a new one (then ``path`` may be ``None``
    and the caller keeps its sinks). ``blueprint``: ``"saccades"`` (:func:`default_blueprint`
    on ``timeline``), ``"training"`` (:func:`training_blueprint`) or a blueprint.
    ``episodes``: a training run's budget (the curve's x range, the stage colours).
    ``keep_before``: resume a training recording: copy from the earlier file at ``path``
    (or its unfinished ``.partial``) every batch logged at an episode before this one; the
    caller then logs the learning curve's rows and what follows. ``tension_range``: tensions
    (N) spanning the string colormap; ``None`` takes ``(0, max)`` of the first batch and
    keeps it, so later batches are comparable. ``goal_length``: how far (m) from the centre
    goal arrows reach (default: the model's line of sight). ``wire_radius``: line radius (m)
    of the globe's wireframe; ``series_width``: plot line width (UI points). Other sizes are
    the model's.
    """

    def __init__(
        self,
        path: str | Path | None,
        *,
        model: mujoco.MjModel | None = None,
        app_id: str = "eyesim",
        recording: rr.RecordingStream | None = None,
        sinks: Sequence = (),
        blueprint: str | rrb.Blueprint = "saccades",
        tension_range: tuple[float, float] | None = None,
        colormap: str = "viridis",
        timeline: str = CHAIN,
        goal_length: float | None = None,
        wire_radius: float = 0.0005,
        series_width: float = 1.0,
        episodes: int | None = None,
        keep_before: int | None = None,
    ):
        sinks = list(sinks)
        if path is None and recording is None and not sinks:
            raise ValueError("give a path to write, sinks or a recording stream to log into")
        self.path = check_writable(path) if path is not None else None
        self.partial = partial_path(self.path) if self.path is not None else None
        self.geometry = SceneGeometry.from_model(model if model is not None else load_model())
        self.episodes = int(episodes) if episodes is not None else None
        self.tension_range = tension_range
        self.colormap = colormap
        self._lut = colormap_lut(colormap)
        self._stage_lut = colormap_lut(STAGE_COLORMAP)
        self.wire_radius = float(wire_radius)
        self.series_width = float(series_width)
        self.goal_length = (
            float(goal_length) if goal_length is not None
            else float(np.linalg.norm(self.geometry.line_of_sight[1]))
        )
        self.n_saccades = 0
        self.live_lost = False  # a live viewer went away (flush): warned once, files go on
        self.n_steps = 0
        self.n_batches = 0
        self.chain_end = 0.0  # s: where the next saccade starts on the chain timeline
        self.n_curve_rows = 0
        self._labels: set[str] = set()
        self._styled: set[str] = set()  # entities whose static style is logged
        self._closed = False
        self._next_after: float | None = None  # resumed: the last kept saccade's chain start
        kept = (self._read_kept(int(keep_before))
                if keep_before is not None and self.path is not None else [])

        self._own = recording is None
        self.rec = recording if recording is not None else rr.RecordingStream(
            app_id, recording_id=uuid.uuid4()
        )
        if isinstance(blueprint, str):
            if blueprint not in ("saccades", "training"):
                raise ValueError(f"blueprint must be 'saccades', 'training' or a Blueprint, "
                                 f"got {blueprint!r}")
            blueprint = (training_blueprint(self.geometry, episodes=self.episodes)
                         if blueprint == "training"
                         else default_blueprint(self.geometry, timeline))
        if sinks:
            files = [rr.FileSink(self.partial)] if self.partial is not None else []
            self.rec.set_sinks(*files, *sinks, default_blueprint=blueprint)
        elif self.partial is not None:
            try:
                self.rec.save(self.partial, default_blueprint=blueprint)
            except Exception as exc:  # rerun reports sink failures as RuntimeError
                raise RecordingPathError(f"cannot write recording {self.path}: {exc}") from exc
        else:
            self.rec.send_blueprint(blueprint)
        # static data first, so a file still streaming in already shows the scene
        self._log_static()
        self._log_main_sequence_frame()
        self.flush()
        if kept:
            self.rec.send_chunks(kept)
            self.flush()
        if self.path is not None:
            _resume_path(self.path).unlink(missing_ok=True)  # what it held is in .partial now

    # ------------------------------------------------------------------ resume
    def _read_kept(self, before: int) -> list:
        """The earlier recording's batches at episodes before ``before`` (see ``keep_before``).

        Reads ``path.resume`` (a resume that was itself interrupted), else the unfinished
        ``.partial`` (moved to ``.resume`` first, so a kill now loses nothing), else the
        complete file. Keeps temporal chunks with an ``episode`` index all below ``before``
        (not the learning curve, which the caller logs again from metrics.csv) and the static
        styles of their entities; restores the chain clock, saccade count and tension range.
        """
        from rerun.chunk import RrdReader

        src = _resume_path(self.path)
        if not src.exists() and self.partial.exists():
            move_atomic(self.partial, src)
        if not src.exists():
            src = self.path
        if not src.exists():
            return []
        with warnings.catch_warnings():  # a killed run's file has no footer: read what is whole
            warnings.simplefilter("ignore")
            chunks = RrdReader(src).stream().to_chunks()
        kept, static, labels, starts = [], [], set(), []
        for chunk in chunks:
            entity = chunk.entity_path.lstrip("/")
            if entity.startswith(CURVE + "/") or entity == CURVE:
                continue
            if chunk.is_static:
                if entity == PROPERTIES_ENTITY:
                    rb = chunk.to_record_batch()
                    col = [c for c in rb.schema.names if c.endswith("tension_range")]
                    if col and self.tension_range is None:
                        self.tension_range = tuple(rb.column(col[0]).to_pylist()[0])
                elif entity.startswith((PLOTS + "/", FIG7 + "/", CHAIN_ROOT + "/")) or (
                        entity.startswith(MAIN_SEQUENCE + "/episode_")):
                    static.append(chunk)
                continue
            if EPISODE not in chunk.timeline_names:
                continue
            rb = chunk.to_record_batch()
            ep = np.asarray(rb.column(EPISODE).to_pylist())
            if ep.size == 0 or ep.max() >= before:
                continue
            kept.append(chunk)
            if entity == f"{MAIN_SEQUENCE}/current":
                labels.update(f"episode_{e}" for e in np.unique(ep))
                starts.extend(_seconds(rb.column(CHAIN)))
                self.n_saccades = max(self.n_saccades,
                                      1 + int(np.max(rb.column(SACCADE).to_pylist())))
        if starts:
            self._next_after = float(max(starts))
        self._labels |= labels
        self.n_batches = len(labels)
        return static + kept

    # ------------------------------------------------------------------ static scene
    def _log_static(self) -> None:
        """The fixed scene and every entity's style, logged once, before any batch.

        String and rod names stay in the hover text (the insertions carry the strings'
        names), so labels do not pile up at the pulleys.
        """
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
        rec.log(STRINGS_PATH, rr.LineStrips3D.from_fields(
            labels=list(g.plant.strings), radii=g.string_radius, show_labels=False), static=True)
        rec.log(RODS, rr.LineStrips3D.from_fields(
            labels=[f"rod_{m}" for m in g.rod_motors], colors=[ROD_COLOR],
            radii=[g.radius[r[0]] for r in g.rod_points], show_labels=False), static=True)
        rec.log(GOAL, rr.Arrows3D.from_fields(colors=[GOAL_COLOR], radii=g.gaze_radius),
                static=True)
        # the goal's end: seen past the tip of the line of sight once the eye is on target
        rec.log(GOAL_MARKER, rr.Points3D.from_fields(colors=[GOAL_COLOR],
                                                     radii=2.5 * g.gaze_radius), static=True)
        for group, names in self.geometry.chain_views.items():
            self._style_chain(chain_entity(group), names)
        self._style_chain(CHAIN_GOAL, ("goal_y", "goal_z"),
                          interpolation=rr.components.InterpolationMode.StepAfter)
        rec.log(f"{MAIN_SEQUENCE}/current", rr.Points2D.from_fields(
            radii=1.6, colors=[GOAL_COLOR], draw_order=20.0), static=True)

    def _style_chain(self, path, names, interpolation=None) -> None:
        self.rec.log(path, rr.SeriesLines(colors=[series_color(x) for x in names],
                                          widths=self.series_width, names=list(names),
                                          interpolation_mode=interpolation), static=True)

    def stage_color(self, episode: int | None) -> tuple[int, int, int, int]:
        """The colour of a training stage: :data:`STAGE_COLORMAP` from untrained (episode 0)
        to trained (the budget ``episodes``); the gaze colour without a budget."""
        if episode is None or not self.episodes:
            return GAZE_COLOR
        x = STAGE_TOP * min(max(episode / self.episodes, 0.0), 1.0)
        c = int(self._stage_lut[int(round(x * (len(self._stage_lut) - 1)))])
        return (c >> 24 & 255, c >> 16 & 255, c >> 8 & 255, c & 255)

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
        Order in the file: the batch's static styles, its goals and main sequence, the scene
        saccade by saccade (chain plots in growing blocks), the overlay; then a flush, so a
        run killed after this call keeps the batch.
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
            self.rec.send_property(PROPERTY, rr.AnyValues(tension_range=list(self.tension_range)))
        if self._next_after is not None:  # resumed: continue the chain after the kept batches
            self.chain_end = self._next_after + _horizon(traj.t)
            self._next_after = None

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
        rel = t - float(traj.t[0])  # time since onset of the logged steps
        chain0 = self.chain_end + _horizon(traj.t) * np.arange(n)  # saccade starts on the chain

        for group, names in PLOT_GROUPS.items():  # the overlay's styles, before any data
            for name in names:
                if name in ("goal_y", "goal_z") and goals_deg is None:
                    continue
                self._style_series(f"{PLOTS}/{group}/{label}/{name}", n, first)
        if n:
            self._log_main_sequence(traj, chain0, episode, label, first)
        else:
            self.flush()
        if goals_deg is not None:
            self._log_goals(goals_deg, t, rel, chain0, episode, label, first)

        plant = self._log_scene(traj, k, rel, chain0, ep, first, pulses, episode)
        overlay = _blocked_transpose(plant[..., :4])  # (4, rows, N): r_x, r_y, r_z, speed
        series = dict(zip(("r_x", "r_y", "r_z", "speed"), overlay, strict=True))
        index = [rr.TimeColumn(TIME, duration=t), *ep]
        for group, names in PLOT_GROUPS.items():
            for name in names:
                if name in series:
                    self._send_series(f"{PLOTS}/{group}/{label}/{name}", series[name], index)
        self.flush()

        self.n_saccades += n
        self.n_steps += n * rows
        self.n_batches += 1
        self.chain_end = float(chain0[-1] + _horizon(traj.t)) if n else self.chain_end
        return label

    def _log_scene(self, traj, k, rel, chain0, ep, first, pulses, episode) -> np.ndarray:
        """Eye transform, strings, rods and the chain plots, one chunk per saccade and entity.

        Works a saccade at a time (its arrays stay in cache, which beats whole-batch numpy
        here; one chunk of the whole batch would also encode several times slower) and
        returns the chain's values: (N, rows, len(chain_lines)), degrees, deg/s and N. The
        chain plots (one entity per view) go out in blocks of 1, 2, 4, ... 64 saccades: the
        first saccade's lines come at once, and few chunks in all.

        The values are computed in float64 and kept to float32 precision (relative 6e-8, far
        below a plot's pixel), then sent as Rerun's float64 scalars: the dropped low mantissa
        bits are zeros that the file's compression packs, 11 % of the file at every = 2
        (``python -m bench.recording --sizes``); the overlay takes the same values.
        """
        g, rec = self.geometry, self.rec
        n = traj.n
        rows = len(np.asarray(traj.t)[k])
        string_idx = np.concatenate(g.string_points)
        string_len = np.array([len(s) for s in g.string_points])
        rod_idx = np.concatenate(g.rod_points) if g.rod_points else np.zeros(0, np.intp)
        rod_len = np.array([len(r) for r in g.rod_points])
        drawn = np.concatenate([string_idx, rod_idx])  # string points, then rod points
        n_str = len(string_idx)
        eye_rest = g.frame_quat[0]
        turned = np.any(eye_rest != [1.0, 0.0, 0.0, 0.0])
        moved = np.any(g.frame_pos[0] != 0.0)
        d_quat = rr.Transform3D.descriptor_quaternion()
        d_strips = rr.LineStrips3D.descriptor_strips()
        d_colors = rr.LineStrips3D.descriptor_colors()
        lines = g.chain_lines
        groups = {grp: np.array([lines.index(x) for x in names])
                  for grp, names in g.chain_views.items()}
        m = g.plant.n_motors
        u_cols, p_cols = slice(4, 4 + m), slice(4 + m, 4 + 2 * m)
        plant = np.empty((n, rows, len(lines)), dtype=np.float32)
        if pulses is None:
            plant[..., p_cols] = np.nan
        deg = 180.0 / np.pi
        sent, block = 0, 1
        for i in range(n):
            index = [
                rr.TimeColumn(SACCADE, sequence=np.full(rows, first + i)),
                rr.TimeColumn(CHAIN, duration=chain0[i] + rel),
                *ep,
            ]
            quat = traj.quat[i, k]
            row = plant[i]
            np.multiply(rotations.quat_to_rotvec(quat), deg, out=row[:, 0:3])
            np.multiply(np.linalg.norm(traj.omega[i, k], axis=-1), deg, out=row[:, 3])
            np.multiply(traj.u[i, k], deg, out=row[:, u_cols])
            if pulses is not None:
                np.multiply(pulses[i, k], deg, out=row[:, p_cols])
            row[:, 4 + 2 * m:] = traj.tension[i, k]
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
            if len(rod_len):
                rec.send_columns(RODS, indexes=index, columns=[
                    _column(d_strips, _strips(pts[:, n_str:], rod_len), len(rod_len), rows),
                ])
            if i + 1 - sent >= block or i == n - 1:
                on_chain = [rr.TimeColumn(CHAIN, duration=(chain0[sent:i + 1, None]
                                                           + rel).ravel())]
                if episode is not None:
                    on_chain.append(rr.TimeColumn(
                        EPISODE, sequence=np.full((i + 1 - sent) * rows, episode)))
                for grp, cols in groups.items():
                    self._send_chain(chain_entity(grp), plant[sent:i + 1][..., cols], on_chain)
                sent, block = i + 1, min(2 * block, 64)
        return plant

    def _log_goals(self, goals_deg, t, rel, chain0, episode, label, first) -> None:
        """Goal arrows and markers (one per saccade, at its first step) and goal lines in the
        rotation plots. On the chain the goal is a step: each saccade's goal from its onset to
        the next one's."""
        n = goals_deg.shape[0]
        d = goal_direction(goals_deg)
        r = self.geometry.globe_radius
        index = [
            rr.TimeColumn(SACCADE, sequence=first + np.arange(n)),
            rr.TimeColumn(CHAIN, duration=chain0),
        ]
        if episode is not None:
            index.append(rr.TimeColumn(EPISODE, sequence=np.full(n, episode)))
        self.rec.send_columns(
            GOAL, indexes=index,
            columns=rr.Arrows3D.columns(origins=r * d, vectors=(self.goal_length - r) * d),
        )
        self.rec.send_columns(GOAL_MARKER, indexes=index,
                              columns=rr.Points3D.columns(positions=self.goal_length * d))
        ends = [rr.TimeColumn(TIME, duration=[t[0], t[-1]])]
        if episode is not None:
            ends.append(rr.TimeColumn(EPISODE, sequence=[episode, episode]))
        for c, name in enumerate(("goal_y", "goal_z")):
            self._send_series(f"{PLOTS}/rotation/{label}/{name}",
                              np.tile(goals_deg[:, c], (2, 1)), ends)
        # one point per saccade held until the next (step interpolation), and the last's end
        on_chain = [rr.TimeColumn(CHAIN, duration=np.append(chain0, chain0[-1] + rel[-1]))]
        if episode is not None:
            on_chain.append(rr.TimeColumn(EPISODE, sequence=np.full(n + 1, episode)))
        held = np.vstack([goals_deg, goals_deg[-1:]])[:, None]
        self._send_chain(CHAIN_GOAL, held, on_chain)

    def _send_chain(self, path, values, index) -> None:
        """One chain entity: ``values`` (N, rows, m) row by row (styled in _log_static)."""
        n, rows, m = values.shape
        flat = pa.array(np.ascontiguousarray(values, dtype=float).reshape(-1))
        self.rec.send_columns(path, indexes=index, columns=[
            _column(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(flat), m, n * rows)
        ])

    # ------------------------------------------------------------------ main sequence
    def _log_main_sequence_frame(self) -> None:
        """Axes with ticks every 10 deg and 100 deg/s, and the human band (static); the band's
        name above the plot, clear of the points."""
        rec, ys = self.rec, SPEED_SCALE
        a_max, y_max = MS_AMPLITUDE_MAX, ys * MS_SPEED_MAX
        tick = 1.2
        xt = np.arange(10.0, a_max + 1e-9, 10.0)
        yt = np.arange(100.0, MS_SPEED_MAX + 1e-9, 100.0)
        strips = [[[0.0, 0.0], [a_max, 0.0]], [[0.0, 0.0], [0.0, -y_max]]]
        strips += [[[x, 0.0], [x, tick]] for x in xt] + [[[0.0, -ys * v], [-tick, -ys * v]]
                                                        for v in yt]
        rec.log(f"{MAIN_SEQUENCE}/axes", rr.LineStrips2D(strips, colors=[AXIS_COLOR], radii=0.15,
                                                         draw_order=5.0), static=True)
        ticks = [(x, 3.5, f"{x:g}") for x in xt] + [(-5.5, -ys * v, f"{v:g}") for v in yt]
        ticks += [(0.5 * a_max, 8.0, "amplitude (deg)"), (4.0, -y_max - 4.0, "peak speed (deg/s)")]
        rec.log(f"{MAIN_SEQUENCE}/axes/labels",
                rr.Points2D([(x, y) for x, y, _ in ticks], labels=[txt for *_, txt in ticks],
                            radii=0.01, colors=[AXIS_COLOR], show_labels=True), static=True)
        (v_lo, v_hi), (c_lo, c_hi) = HUMAN_BAND["vmax_deg_s"], HUMAN_BAND["c_deg"]
        a = np.linspace(0.0, a_max, 141)
        low, high = main_sequence(a, v_lo, c_hi), main_sequence(a, v_hi, c_lo)
        fill = [[[x, -ys * lo], [x, -ys * hi]] for x, lo, hi in zip(a, low, high, strict=True)]
        rec.log(f"{MAIN_SEQUENCE}/human_band", rr.LineStrips2D(
            fill, colors=[BAND_COLOR], radii=0.6 * (a[1] - a[0]), draw_order=1.0), static=True)
        rec.log(f"{MAIN_SEQUENCE}/human_band/edges", rr.LineStrips2D(
            [np.column_stack([a, -ys * low]), np.column_stack([a, -ys * high])],
            colors=[BAND_EDGE_COLOR], radii=0.2, draw_order=2.0), static=True)
        rec.log(f"{MAIN_SEQUENCE}/human_band/label", rr.Points2D(
            [(0.62 * a_max, -y_max - 9.0)], colors=[BAND_EDGE_COLOR], radii=0.01,
            labels=[f"grey band: human, Vmax {v_lo:g}-{v_hi:g} deg/s, C {c_lo:g}-{c_hi:g} deg"],
            show_labels=True), static=True)

    def _log_main_sequence(self, traj, chain0, episode, label, first) -> None:
        """Peak speed against amplitude of the batch's saccades (static, in the batch's stage
        colour); a marker on the current one. Flushes the batch's static styles first."""
        n = traj.n
        ends = rotations.quat_to_rotvec(traj.quat[:, [0, -1]])
        amplitude = np.degrees(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=-1))
        omega = traj.omega
        peak = np.degrees(np.sqrt(np.einsum("ntc,ntc->nt", omega, omega).max(axis=1)))
        xy = np.column_stack([amplitude, -SPEED_SCALE * peak])
        stage = "" if episode is None else f", episode {episode}"
        self.rec.log(f"{MAIN_SEQUENCE}/{label}", rr.Points2D(
            xy, radii=0.6, colors=[self.stage_color(episode)], draw_order=10.0,
            labels=[f"#{first + i}: {a:.1f} deg, {v:.0f} deg/s{stage}"
                    for i, (a, v) in enumerate(zip(amplitude, peak, strict=True))],
            show_labels=False), static=True)
        self.flush()  # the static styles (batched by the SDK) before the columns below
        index = [rr.TimeColumn(CHAIN, duration=chain0),
                 rr.TimeColumn(SACCADE, sequence=first + np.arange(n))]
        if episode is not None:
            index.append(rr.TimeColumn(EPISODE, sequence=np.full(n, episode)))
        self.rec.send_columns(f"{MAIN_SEQUENCE}/current", indexes=index,
                              columns=rr.Points2D.columns(positions=xy))

    # ------------------------------------------------------------------ Fig. 7
    def log_fig7(self, traj: Trajectory, goals_deg: np.ndarray, episode: int) -> None:
        """Fig. 7 of one evaluation: r_z and r_y (deg) against time of the saccades to
        ``goals_deg`` (the Fig. 7 goals), one cell per goal and component (:data:`FIG7_ROWS`),
        on the ``episode`` timeline in the stage colour (later stages drawn on top)."""
        if self._closed:
            raise RuntimeError("the recorder is closed")
        goals = np.asarray(goals_deg, dtype=float)
        t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        rv = np.degrees(rotations.quat_to_rotvec(traj.quat))
        (w, h), (gx, gy) = FIG7_CELL, FIG7_GAP
        if FIG7 not in self._styled:
            self._styled.add(FIG7)
            self._log_fig7_frame(goals, float(t[-1]))
        strips = []
        for j, goal in enumerate(goals):
            scale = h / (1.25 * max(np.max(np.abs(goal)), 1e-9))
            for r, (_, c) in enumerate(FIG7_ROWS):
                x0, y0 = j * (w + gx), r * (h + gy) + h
                strips.append(np.column_stack([x0 + w * t / max(t[-1], 1e-12),
                                               y0 - scale * rv[j, :, c]]))
        color = self.stage_color(episode)
        frac = 0.0 if not self.episodes else episode / self.episodes
        self.rec.send_columns(
            f"{FIG7}/stages",
            indexes=[rr.TimeColumn(EPISODE, sequence=[int(episode)])],
            columns=rr.LineStrips2D.columns(
                strips=strips, colors=[color] * len(strips), radii=[0.35] * len(strips),
                labels=[f"episode {episode}"] * len(strips),
                draw_order=[10.0 + 10.0 * frac] * len(strips),
            ).partition([len(strips)]),
        )
        self.flush()

    def _log_fig7_frame(self, goals: np.ndarray, duration_s: float) -> None:
        """Cell frames, dashed goal lines, titles, tick labels and the stage colour bar."""
        (w, h), (gx, gy) = FIG7_CELL, FIG7_GAP
        frames, dashes, points, texts = [], [], [], []
        for j, goal in enumerate(goals):
            scale = h / (1.25 * max(np.max(np.abs(goal)), 1e-9))
            for r, (name, c) in enumerate(FIG7_ROWS):
                x0, y0 = j * (w + gx), r * (h + gy) + h
                frames.append([[x0, y0 - h], [x0, y0], [x0 + w, y0]])
                yg = y0 - scale * goal[c - 1]
                dashes += [[[x, yg], [min(x + 2.0, x0 + w), yg]]
                           for x in np.arange(x0, x0 + w, 4.0)]
                points += [(x0 + 0.5 * w, y0 - h - 3.0), (x0 - 5.0, yg), (x0 - 3.0, y0),
                           (x0 + w, y0 + 3.5)]
                texts += [f"goal ({goal[0]:g}, {goal[1]:g}): {name}", f"{goal[c - 1]:g}", "0",
                          f"{1e3 * duration_s:.0f} ms"]
        rows = len(FIG7_ROWS) * (h + gy)
        bar_w = len(goals) * (w + gx) - gx
        levels = 32
        bar = [[[bar_w * i / levels, rows + 9.0], [bar_w * (i + 1) / levels, rows + 9.0]]
               for i in range(levels)]
        bar_colors = [self.stage_color(int(round((self.episodes or 0) * i / (levels - 1))))
                      for i in range(levels)]
        top = f"episode {self.episodes}: trained" if self.episodes else "trained"
        points += [(0.15 * bar_w, rows + 13.5), (0.85 * bar_w, rows + 13.5)]  # inside the view
        texts += ["episode 0: untrained", top]
        rec = self.rec
        rec.log(f"{FIG7}/axes", rr.LineStrips2D(frames, colors=[AXIS_COLOR], radii=0.15),
                static=True)
        rec.log(f"{FIG7}/goals", rr.LineStrips2D(dashes, colors=[AXIS_COLOR], radii=0.15),
                static=True)
        rec.log(f"{FIG7}/labels", rr.Points2D(points, labels=texts, radii=0.01,
                                              colors=[AXIS_COLOR], show_labels=True),
                static=True)
        rec.log(f"{FIG7}/stage_bar", rr.LineStrips2D(bar, colors=bar_colors, radii=1.2),
                static=True)
        rec.log(f"{FIG7}/stages", rr.LineStrips2D.from_fields(show_labels=False), static=True)
        self.flush()  # before the first stage's columns

    # ------------------------------------------------------------------ learning curve
    def log_curve(self, rows: Sequence[dict], episode_key: str = "episodes") -> int:
        """Log the learning-curve rows (metrics.csv rows) not logged yet; return how many.

        Each numeric column becomes ``curve/<group>/<column>`` (:data:`CURVE_GROUPS`), one row
        per evaluation on the ``episode`` timeline at ``row[episode_key]``.
        """
        if self._closed:
            raise RuntimeError("the recorder is closed")
        new = list(rows)[self.n_curve_rows:]
        if not new:
            return 0
        group_of = {c: g for g, (_, cols) in CURVE_GROUPS.items() for c in cols}
        episodes = [int(r[episode_key]) for r in new]
        names = [c for c in new[0] if c != episode_key
                 and all(isinstance(r.get(c), (int, float, np.number)) for r in new)]
        index = [rr.TimeColumn(EPISODE, sequence=episodes)]
        for c in names:
            path = f"{CURVE}/{group_of.get(c, 'other')}/{c}"
            if path not in self._styled:
                self._styled.add(path)
                self.rec.log(path, rr.SeriesLines(names=[c], widths=1.5 * self.series_width),
                             static=True)
        self.flush()
        for c in names:
            path = f"{CURVE}/{group_of.get(c, 'other')}/{c}"
            self.rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(
                scalars=np.array([float(r[c]) for r in new])))
        self.flush()
        self.n_curve_rows += len(new)
        return len(new)

    def _style_series(self, path, n, first) -> None:
        name = path.rsplit("/", 1)[-1]
        self.rec.log(
            path,
            rr.SeriesLines(colors=[SERIES_COLORS[name]], widths=self.series_width,
                           names=[f"{name} #{first + i}" for i in range(n)]),
            static=True,
        )

    def _send_series(self, path, values, index) -> None:
        """One entity: row ``k`` of ``values`` (rows, N) holds step k of every saccade."""
        rows, n = values.shape
        flat = pa.array(np.ascontiguousarray(values, dtype=float).reshape(-1))
        self.rec.send_columns(path, indexes=index, columns=[
            _column(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(flat), n, rows)
        ])

    # ------------------------------------------------------------------ closing
    def flush(self) -> None:
        """Push everything logged so far to the file (and the live viewer, if any). A live
        viewer that went away costs one warning line, never the run: the SDK writes the file
        sink all the same (:meth:`close` finishes it)."""
        try:
            self.rec.flush()
        except RuntimeError as exc:  # the gRPC sink's: "gRPC connection severed", ...
            if "grpc" not in str(exc).lower():
                raise
            if not self.live_lost:
                first = (str(exc).splitlines() or [""])[0]
                print(f"warning: the live viewer went away ({first}); recording to the file "
                      f"goes on", file=sys.stderr)
            self.live_lost = True

    def close(self) -> None:
        """Flush and, for a stream this recorder opened, finish the file and give it its
        name (idempotent)."""
        if self._closed:
            return
        self.flush()
        if self._own:
            self.rec.disconnect()
        if self.partial is not None and self.partial.exists():
            move_atomic(self.partial, self.path)
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _seconds(column) -> list[float]:
    """A duration column of a record batch (ns) -> seconds."""
    return [v / 1e9 for v in pa.compute.cast(column, pa.int64()).to_pylist()]


def _blocked_transpose(x: np.ndarray, block: int = 64) -> np.ndarray:
    """``x`` (N, rows, m) -> contiguous (m, rows, N), a block of saccades at a time (cache)."""
    n, rows, m = x.shape
    out = np.empty((m, rows, n))
    for s in range(0, n, block):
        out[:, :, s:s + block] = x[s:s + block].transpose(2, 1, 0)
    return out


def _horizon(t: np.ndarray) -> float:
    """Chain period of saccades sampled at ``t``: their duration plus one step (s)."""
    t = np.asarray(t, dtype=float)
    return float(t[-1] - t[0] + (t[1] - t[0] if len(t) > 1 else 1e-3))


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
    "scene_framing",
    "training_blueprint",
    "goal_direction",
    "quat_matrix",
    "record_saccades",
    "tension_colors",
]
