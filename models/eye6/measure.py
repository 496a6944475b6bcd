"""Measure eye6.xml (straight cables) and eye6_wrap.xml (cables wrap the globe) with MuJoCo.

    python models/eye6/measure.py

Prints the figures of models/eye6/README.md ("Measured behaviour"): the cable lengths, tensions
and net torque at primary, the equilibrium that the primary motor angles hold with and without
wrapping, and the moment arms dL/d(angle) of every cable about y and z at 0 and +-30 deg.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
CABLES = ("IR", "MR", "SR", "LR", "IO", "SO")


def load(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(HERE / name))


def motor_angles(model: mujoco.MjModel) -> np.ndarray:
    adr = model.numeric_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC,
                                              "eyesim:primary_motors")]
    return model.numeric_data[adr:adr + len(CABLES)].copy()


def spindle_pos(model: mujoco.MjModel, theta: np.ndarray) -> np.ndarray:
    """Spindle positions: rest + r theta e (the linear motors of the custom text)."""
    out = np.empty((len(CABLES), 3))
    for i, c in enumerate(CABLES):
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, f"eyesim:motor:{c}")
        adr, size = model.text_adr[tid], model.text_size[tid]
        words = bytes(model.text_data[adr:adr + size]).rstrip(b"\0").decode().split()
        e, gain = np.array(words[2:5], dtype=float), float(words[5])
        out[i] = model.body(words[0]).pos + gain * theta[i] * e
    return out


def pose(model, data, theta, quat=(1.0, 0.0, 0.0, 0.0)):
    """Eye at quat (w, x, y, z), at rest, spindles at motor angles theta; mj_forward."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = quat
    data.mocap_pos[:] = spindle_pos(model, theta)
    mujoco.mj_forward(model, data)


def tensions(model, data) -> np.ndarray:
    stretch = data.ten_length - model.tendon_lengthspring[:, 1]
    return model.tendon_stiffness * np.maximum(stretch, 0.0)


def settle(model, data, theta, seconds=8.0):
    """Hold the spindles at theta from primary and simulate; the final rotation vector (deg)."""
    pose(model, data, theta)
    mujoco.mj_step(model, data, nstep=int(round(seconds / model.opt.timestep)))
    rotvec = Rotation.from_quat(data.qpos, scalar_first=True).as_rotvec()
    return np.degrees(rotvec), data.qvel.copy()


def moment_arms(model, data, theta, axis: int, angle_deg: float, h=1e-6) -> np.ndarray:
    """dL/d(phi) (m/rad) of every cable at the eye turned by angle_deg about head axis `axis`,
    phi a further rotation about the same head axis (central difference)."""
    a = np.zeros(3)
    a[axis] = 1.0
    lengths = []
    for phi in (np.radians(angle_deg) - h, np.radians(angle_deg) + h):
        q = Rotation.from_rotvec(phi * a).as_quat(scalar_first=True)
        pose(model, data, theta, q)
        lengths.append(data.ten_length.copy())
    return (lengths[1] - lengths[0]) / (2 * h)


def stiffness(model, data, theta, h=1e-6) -> np.ndarray:
    """Passive stiffness at primary: -d(cable torque)/d(rotation vector), central difference."""
    out = np.empty((3, 3))
    for j in range(3):
        torques = []
        for sign in (-1.0, 1.0):
            rv = np.zeros(3)
            rv[j] = sign * h
            pose(model, data, theta, Rotation.from_rotvec(rv).as_quat(scalar_first=True))
            rot = Rotation.from_rotvec(rv).as_matrix()
            torques.append(rot @ data.qfrc_spring)  # eye-frame dofs -> head frame
        out[:, j] = -(torques[1] - torques[0]) / (2 * h)
    return out


def wrap_report(model, data) -> dict[str, float]:
    """For each cable that touches the globe: the arc length on the sphere (m)."""
    out = {}
    for i, c in enumerate(CABLES):
        adr, num = data.ten_wrapadr[i], data.ten_wrapnum[i]
        pts = data.wrap_xpos.reshape(-1, 3)[adr:adr + num]
        objs = data.wrap_obj.ravel()[adr:adr + num]
        on = np.flatnonzero(objs >= 0)  # wrap_obj: -1 site, >= 0 the geom's tangent points
        if on.size:
            p, q = pts[on[0]], pts[on[-1]]
            r = np.linalg.norm(p)
            out[c] = r * np.arccos(np.clip(p @ q / (np.linalg.norm(p) * np.linalg.norm(q)), -1, 1))
    return out


def main() -> None:
    np.set_printoptions(precision=4, suppress=True)
    reference = motor_angles(load("eye6.xml"))
    for name in ("eye6.xml", "eye6_wrap.xml"):
        m = load(name)
        d = mujoco.MjData(m)
        theta = reference
        print(f"== {name}")
        own = motor_angles(m)
        if not np.array_equal(own, theta):
            pose(m, d, own)
            print("  its own primary motor angles (rad):", repr(own))
            print("    - reference (rad):", own - theta)
            print("    net torque there (N m):", d.qfrc_spring, "tensions (N):", tensions(m, d))
        pose(m, d, theta)
        print("  at the reference (straight-path) primary motor angles:")
        print("  primary lengths (mm):", d.ten_length * 1000)
        print("  primary tensions (N):", tensions(m, d))
        print("  net cable torque at primary (N m):", d.qfrc_spring, "|.| =",
              np.linalg.norm(d.qfrc_spring))
        arcs = {k: round(float(v) * 1000, 3) for k, v in wrap_report(m, d).items()}
        print("  wrapped arcs at primary (mm):", arcs)
        k = stiffness(m, d, own)
        print("  passive stiffness at primary, own angles (N m/rad):\n", k)
        b = m.dof_damping[0]
        print("  time constants b/K (ms, x y z):", 1000 * b / np.diag(k),
              " I/b (ms):", 1000 * m.body("eyeball").inertia / b)
        rv, w = settle(m, d, theta)
        print("  equilibrium at these motor angles, rotvec (deg):", rv,
              "|qvel|", np.linalg.norm(w))
        print("  tensions there (N):", tensions(m, d),
              "residual torque:", np.linalg.norm(d.qfrc_spring))
        for axis, label in ((1, "y"), (2, "z")):
            for ang in (-30.0, 0.0, 30.0):
                arms = moment_arms(m, d, theta, axis, ang)
                print(f"  moment arms about {label} at {ang:+.0f} deg (mm/rad):", arms * 1000)
        for ang in (-30.0, 30.0):
            for axis, label in ((1, "y"), (2, "z")):
                a = np.zeros(3)
                a[axis] = 1.0
                q = Rotation.from_rotvec(np.radians(ang) * a).as_quat(scalar_first=True)
                pose(m, d, theta, q)
                arcs = {k: round(float(v) * 1000, 2) for k, v in wrap_report(m, d).items()}
                print(f"  wrapped arcs at {label} {ang:+.0f} deg (mm):", arcs)


if __name__ == "__main__":
    main()
