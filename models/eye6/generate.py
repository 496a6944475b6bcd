"""Write eye6.xml and eye6_wrap.xml from the six-cable eye's figures (run from anywhere).

    python models/eye6/generate.py          # rewrite both files
    python models/eye6/generate.py --check  # exit 1 if a file differs from what it would write

The two models are one model: the straight-path eye6.xml and eye6_wrap.xml, whose cables also
wrap the globe, differ only in the wrap elements of the six tendons (and their names). Every
derived figure (the cable directions e, the rest lengths l0, the stiffnesses k / l0, the spindle
positions) is computed here from the coordinates below at full double precision, so the XML
holds no hand-rounded numbers. Figures and derivation: models/eye6/README.md.
"""
# ruff: noqa: E501 (the XML template lines are as long as the XML they write)
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

CABLES = ("IR", "MR", "SR", "LR", "IO", "SO")  # the motor order (of every array)
# insertion E on the globe at primary and head point H (the pulley), head frame, given in mm
# and rounded to the nearest double of the metre value (so that the XML reads 0.0393, not
# 0.039299999999999995)
INSERTION = np.round(np.array([(-2.0, -1.4, -40.0), (7.7, 39.3, 0.0), (-2.0, 0.8, 40.0),
                      (7.7, -39.3, 0.0), (-11.2, -1.4, -38.3), (-11.8, -1.2, 38.1)]) / 1000.0, 10)
HEAD_POINT = np.round(np.array([(-100.1, 40.7, -7.8), (-100.1, 51.6, 3.5), (-100.1, 40.7, 14.9),
                       (-100.1, 29.6, 3.5), (45.0, 37.5, -62.0), (45.0, 37.5, 62.0)]) / 1000.0, 10)
SPINDLE_OFFSET = np.array([0.040, 0.040, 0.040, 0.040, 0.065, 0.065])  # d, metres
K = 20.0  # N: each cable's stiffness is K / l0
SPINDLE_RADIUS = 0.024  # r, m/rad
# motor angles (rad) that hold the eye at primary (net cable torque 0 there, straight paths)
PRIMARY_ANGLES = np.array([2.01893712481317, 1.96299387485996, 1.98106292418320,
                           2.03700617391867, 1.97146423659847, 2.02853581254045])

RADIUS = 0.0395  # globe, m
INERTIA = (4.759e-4, 4.316e-4, 3.956e-4)  # kg m^2, about the centre
# the mass of a uniform sphere of this radius whose moment is the mean principal moment
# (5 I / (2 R^2)); the ball joint sits at the centre of mass and gravity is off, so the mass
# never enters the eye's (purely rotational) dynamics
MASS = 0.696
DAMPING = 0.04  # N m s/rad
SIDE_SITE_DISTANCE = 1.5  # side sites sit at 1.5 globe radii from the centre


def geometry() -> dict[str, np.ndarray]:
    """The derived figures: e = (H - E)/|H - E|, l0 = |H - E| + d, spindle rest H + d e."""
    span = np.linalg.norm(HEAD_POINT - INSERTION, axis=1)
    e = (HEAD_POINT - INSERTION) / span[:, None]
    l0 = span + SPINDLE_OFFSET
    return {"e": e, "l0": l0, "stiffness": K / l0,
            "spindle": HEAD_POINT + SPINDLE_OFFSET[:, None] * e,
            "side": side_sites()}


def side_sites() -> np.ndarray:
    """Side sites for the wrapping variant, in the eye frame (at primary).

    In the plane through the globe centre O, the insertion E and the head point H, the tangent
    from H touches the sphere at two points; T is the one on E's side. A cable that wraps the
    globe runs from E along the great-circle arc to T and leaves it straight for H. The side
    site sits outside the globe above the middle of that arc (direction (E/|E| + T/|T|)), so
    MuJoCo picks that arc and never the one around the far side of the globe.
    """
    out = np.empty((len(CABLES), 3))
    for i in range(len(CABLES)):
        h = HEAD_POINT[i]
        u = h / np.linalg.norm(h)
        v = INSERTION[i] - (INSERTION[i] @ u) * u
        v /= np.linalg.norm(v)
        cos_a = RADIUS / np.linalg.norm(h)
        t = cos_a * u + np.sqrt(1.0 - cos_a**2) * v
        m = INSERTION[i] / np.linalg.norm(INSERTION[i]) + t
        out[i] = SIDE_SITE_DISTANCE * RADIUS * m / np.linalg.norm(m)
    return out


DIGITS = 12  # significant digits of every number written (see _v)


def _v(x) -> str:
    """Numbers as the XML holds them: rounded to DIGITS significant digits.

    The derived figures are computed at full double precision, but their last bits depend on
    the platform's libm (sqrt, trigonometry) and on MuJoCo's solver; rounded to 12 significant
    digits (1e-12 relative, far below any physical effect) the text is the same on every CPU,
    so that --check means "the file is what the generator writes" everywhere.
    """
    return " ".join(_num(float(c)) for c in np.atleast_1d(x))


def _num(c: float) -> str:
    text = f"{c:.{DIGITS}g}"
    return "0" if text == "-0" else text


# antagonist pairs (first, second): a pair's differential correction raises the first motor's
# angle and lowers the second's by the same amount, so each pair's sum (pretension) is kept
PAIRS = (("IR", "SR"), ("LR", "MR"), ("SO", "IO"))


def pair_matrix() -> np.ndarray:
    """(6, 3): column p is +1 on pair p's first motor and -1 on its second."""
    s = np.zeros((len(CABLES), len(PAIRS)))
    for p, (a, b) in enumerate(PAIRS):
        s[CABLES.index(a), p], s[CABLES.index(b), p] = 1.0, -1.0
    return s


def wrapped_primary_angles() -> np.ndarray:
    """Motor angles that hold the WRAPPED eye at primary.

    The reference angles do not: wrapping lengthens LR (and IR, SR) at primary and turns the
    cables' lines of action, which leaves a net torque. At a fixed eye pose the torque is affine
    in the motor angles while every cable is taut (each tension is (k / l0) r theta + const
    along a fixed line of action), so one linear solve is exact: the reference angles plus the
    antagonist-pair differential correction (pair_matrix) that zeroes MuJoCo's net cable
    torque at primary. Rounded to 14 decimals, as the reference angles are given.
    """
    import mujoco  # only the wrapping variant needs MuJoCo to be written

    model = mujoco.MjModel.from_xml_string(model_xml(True, PRIMARY_ANGLES))
    data = mujoco.MjData(model)
    e = geometry()["e"]

    def torque(theta):
        mujoco.mj_resetDataKeyframe(model, data, 0)
        data.mocap_pos[:] = HEAD_POINT + (SPINDLE_OFFSET + SPINDLE_RADIUS * theta)[:, None] * e
        mujoco.mj_forward(model, data)
        return data.qfrc_spring.copy()

    tau0 = torque(PRIMARY_ANGLES)
    s = pair_matrix()
    jac = np.stack([torque(PRIMARY_ANGLES + s[:, p]) - tau0 for p in range(s.shape[1])], axis=1)
    return np.round(PRIMARY_ANGLES + s @ np.linalg.solve(jac, -tau0), 14)


def model_xml(wrap: bool, primary: np.ndarray | None = None) -> str:
    """The model's XML; primary: the motor angles of eyesim:primary_motors and the keyframe
    (default: the reference angles for the straight model, wrapped_primary_angles() for the
    wrapping one)."""
    if primary is None:
        primary = wrapped_primary_angles() if wrap else PRIMARY_ANGLES
    g = geometry()
    spindle_primary = HEAD_POINT + (SPINDLE_OFFSET + SPINDLE_RADIUS * primary)[:, None] * g["e"]
    name = "eye6_wrap" if wrap else "eye6"
    lines = [f"""<!--
  {name}: the six-cable biomimetic eye (the paper's future-work plant: six motors, each winding
  one elastic, tension-only cable that pulls the globe; no antagonist pairs are built in).
  {"Cables wrap the globe sphere between the pulley and the insertion." if wrap else "Straight cable paths (no wrapping); eye6_wrap.xml is the same model with wrapping."}
  WRITTEN BY models/eye6/generate.py: edit that file, not this one. Figures, derivation and
  measured behaviour: models/eye6/README.md. Lights, cameras and <visual>: scene.xml.

  Frame: head-fixed, x forward (primary line of sight), y left, z up, eye centre at the origin;
  a right eye (+y medial). SI units (m, kg, s, rad, N). Gravity off, contacts off.

  Motor: cable C's spindle is the mocap body spindle_C. At motor angle theta it sits at
  H + (d + r theta) e, on the straight continuation e = (H - E)/|H - E| of the cable beyond the
  pulley H, so the cable's path length is |H - R E| + d + r theta exactly (for d + r theta > 0).
  Cable law: springlength="0 l0" is a dead band, so the cable pulls with (k / l0) (L - l0) when
  L > l0 and exerts nothing when slack; l0 = |H - E| + d, k = 20 N.
-->
<mujoco model="{name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <!-- every default lives in the model-named class "eye6": nothing leaks into an including file -->
  <default>
    <default class="eye6">
      <site size="0.002" group="2"/>
      <geom contype="0" conaffinity="0" group="1"/>
      <default class="globe">
        <geom type="sphere" size="{_v(RADIUS)}" rgba="0.95 0.95 0.92 0.6"/>
      </default>
      <default class="gaze">
        <geom type="capsule" size="0.0015" fromto="{_v(RADIUS)} 0 0 0.075 0 0" rgba="0.1 0.3 0.9 1"/>
      </default>
      <default class="spindle">
        <geom type="sphere" size="0.005" rgba="0.3 0.3 0.3 1"/>
        <site type="sphere" size="0.003" rgba="0.9 0.5 0.1 1"/>
      </default>
      <default class="pulley">
        <site type="sphere" size="0.004" rgba="0.4 0.4 0.8 1"/>
      </default>
      <default class="insertion">
        <site type="sphere" size="0.002" rgba="0.8 0.1 0.1 1"/>
      </default>
      <default class="side">
        <site type="sphere" size="0.0015" rgba="0.2 0.7 0.2 1" group="3"/>
      </default>
      <default class="cable">
        <tendon width="0.0008" rgba="0.85 0.15 0.15 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- the eyeball: a free rotation about its centre -->
    <body name="eyeball" pos="0 0 0" childclass="eye6">
      <joint name="eye" type="ball" damping="{_v(DAMPING)}"/>
      <inertial pos="0 0 0" mass="{_v(MASS)}" diaginertia="{_v(INERTIA)}"/>
      <geom name="globe" class="globe"/>
      <geom name="line_of_sight" class="gaze"/>
      <site name="gaze" pos="{_v(RADIUS)} 0 0" size="0.003" rgba="0.1 0.3 0.9 1" group="1"/>
      <!-- cable insertions E at primary (eye frame = head frame) -->"""]
    for i, c in enumerate(CABLES):
        lines.append(f'      <site name="ins_{c}" class="insertion" pos="{_v(INSERTION[i])}"/>')
    if wrap:
        lines.append("      <!-- side sites: which side of the globe each cable wraps (generate.py, side_sites) -->")
        for i, c in enumerate(CABLES):
            lines.append(f'      <site name="side_{c}" class="side" pos="{_v(g["side"][i])}"/>')
    lines.append("    </body>\n")
    lines.append("    <!-- head points H: fixed pulleys -->")
    for i, c in enumerate(CABLES):
        lines.append(f'    <site name="pulley_{c}" class="pulley" pos="{_v(HEAD_POINT[i])}"/>')
    lines.append("\n    <!-- motor spindles (mocap; rest position H + d e, motor angle 0) -->")
    for i, c in enumerate(CABLES):
        lines.append(f'    <body name="spindle_{c}" mocap="true" childclass="eye6" pos="{_v(g["spindle"][i])}">\n'
                     f'      <geom class="spindle"/>\n'
                     f'      <site name="spool_{c}" class="spindle"/>\n'
                     f'    </body>')
    lines.append("  </worldbody>\n")
    lines.append("  <!-- cables: spindle -> pulley H -> insertion E; stiffness k / l0 (N/m), dead band [0, l0] -->")
    lines.append("  <tendon>")
    for i, c in enumerate(CABLES):
        lines.append(f'    <spatial name="{c}" class="cable" stiffness="{_v(g["stiffness"][i])}" '
                     f'springlength="0 {_v(g["l0"][i])}">')
        lines.append(f'      <site site="spool_{c}"/>')
        lines.append(f'      <site site="pulley_{c}"/>')
        if wrap:
            lines.append(f'      <geom geom="globe" sidesite="side_{c}"/>')
        lines.append(f'      <site site="ins_{c}"/>')
        lines.append("    </spatial>")
    lines.append("  </tendon>\n")
    lines.append("""  <!-- eyesim's plant description: one linear motor per cable, in the order of every motor
       array: "<mocap body> linear <direction e> <gain r, m/rad>" (the spindle moves by
       r * theta along e). A motor's cable is the spatial tendon that starts on its body.
       eyesim:primary_motors: the motor angles (rad) that hold the eye at primary.{wrap_note}
       eyesim:nominal_antagonists: anatomy's pairs, for the analysis of emergent pairing only
       (nothing in the model or the task couples them). -->
  <custom>""".format(wrap_note=(
        "\n       With wrapping they are not the straight model's reference angles: the\n"
        "       antagonist-pair correction of generate.py, wrapped_primary_angles." if wrap else "")))
    for i, c in enumerate(CABLES):
        lines.append(f'    <text name="eyesim:motor:{c}" data="spindle_{c} linear {_v(g["e"][i])} {_v(SPINDLE_RADIUS)}"/>')
    lines.append('    <text name="eyesim:nominal_antagonists" data="MR LR SR IR SO IO"/>')
    lines.append(f'    <numeric name="eyesim:primary_motors" data="{_v(primary)}"/>')
    lines.append("  </custom>\n")
    lines.append("  <sensor>")
    for c in CABLES:
        lines.append(f'    <tendonpos name="len_{c}" tendon="{c}"/>')
    lines.append("""    <!-- the eye's orientation and head-frame angular velocity, sampled by mujoco.rollout -->
    <framequat name="eye_quat" objtype="body" objname="eyeball"/>
    <frameangvel name="eye_angvel" objtype="body" objname="eyeball"/>
  </sensor>
""")
    mpos = "\n              ".join(_v(p) for p in spindle_primary)
    mquat = " ".join(["1 0 0 0"] * len(CABLES))
    lines.append(f"""  <!-- primary position: eye at identity, spindles at the primary motor angles -->
  <keyframe>
    <key name="primary" qpos="1 0 0 0" qvel="0 0 0"
         mpos="{mpos}"
         mquat="{mquat}"/>
  </keyframe>
</mujoco>
""")
    return "\n".join(lines)


FILES = {"eye6.xml": False, "eye6_wrap.xml": True}


def main(argv: list[str]) -> int:
    stale = []
    for fname, wrap in FILES.items():
        path, text = HERE / fname, model_xml(wrap)
        if "--check" in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(fname)
        else:
            path.write_text(text)
    if stale:
        print("out of date (run models/eye6/generate.py):", ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
