"""models/eye6: the six-cable eye (straight cables: eye6.xml; wrapping the globe: eye6_wrap.xml).

MuJoCo and numpy only (not eyesim's plant parser). The figures below are the six-cable eye's
(models/eye6/README.md), typed in again here so that the test does not trust the generator.
"""
import importlib.util
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.optimize import root
from scipy.spatial.transform import Rotation

DIR = Path(__file__).resolve().parents[1] / "models" / "eye6"
CABLES = ("IR", "MR", "SR", "LR", "IO", "SO")
E = np.array([(-2.0, -1.4, -40.0), (7.7, 39.3, 0.0), (-2.0, 0.8, 40.0), (7.7, -39.3, 0.0),
              (-11.2, -1.4, -38.3), (-11.8, -1.2, 38.1)]) * 1e-3
H = np.array([(-100.1, 40.7, -7.8), (-100.1, 51.6, 3.5), (-100.1, 40.7, 14.9),
              (-100.1, 29.6, 3.5), (45.0, 37.5, -62.0), (45.0, 37.5, 62.0)]) * 1e-3
D = np.array([40.0, 40.0, 40.0, 40.0, 65.0, 65.0]) * 1e-3
L0_ROUNDED = np.array([151.50, 148.56, 148.84, 167.99, 137.34, 137.77]) * 1e-3
K, R_SPINDLE, RADIUS = 20.0, 0.024, 0.0395
THETA0 = np.array([2.01893712481317, 1.96299387485996, 1.98106292418320, 2.03700617391867,
                   1.97146423659847, 2.02853581254045])
TENSION0_ROUNDED = np.array([6.397, 6.343, 6.389, 5.821, 6.890, 7.068])
L0 = np.linalg.norm(H - E, axis=1) + D
# generate.py writes every number rounded to 12 significant digits (so that its text is the
# same on every CPU): a figure read back from the XML is within 5e-12 relative of its
# full-precision value; 1e-11 leaves room for one more rounding in MuJoCo's parser
XML_RTOL = 1e-11


def cable_law(rotvec: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Straight-path cable law: tensions (N) and the net head-frame torque (N m) on the eye."""
    rot = Rotation.from_rotvec(rotvec).as_matrix()
    ins = E @ rot.T
    span = H - ins
    dist = np.linalg.norm(span, axis=1)
    force = K * np.maximum(0.0, dist + D + R_SPINDLE * theta - L0) / L0
    torque = np.cross(ins, force[:, None] * span / dist[:, None]).sum(axis=0)
    return force, torque


@pytest.fixture(scope="module")
def straight() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(DIR / "eye6.xml"))


@pytest.fixture(scope="module")
def wrapped() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(DIR / "eye6_wrap.xml"))


def _motors(model: mujoco.MjModel) -> list[tuple[str, np.ndarray, float]]:
    """The eyesim:motor:<cable> texts: (mocap body, direction, gain), in the cables' order."""
    out = []
    for c in CABLES:
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, f"eyesim:motor:{c}")
        assert tid >= 0, c
        adr, size = model.text_adr[tid], model.text_size[tid]
        words = bytes(model.text_data[adr:adr + size]).rstrip(b"\0").decode().split()
        assert words[1] == "linear" and len(words) == 6
        out.append((words[0], np.array(words[2:5], dtype=float), float(words[5])))
    return out


def _pose(model, data, theta, rotvec=(0.0, 0.0, 0.0)) -> None:
    """Eye at rotvec, at rest; each spindle at rest + gain * theta * direction; mj_forward."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = Rotation.from_rotvec(rotvec).as_quat(scalar_first=True)
    for i, (body, direction, gain) in enumerate(_motors(model)):
        b = model.body(body)
        data.mocap_pos[b.mocapid[0]] = b.pos + gain * theta[i] * direction
    mujoco.mj_forward(model, data)


def _tensions(model, data) -> np.ndarray:
    return model.tendon_stiffness * np.maximum(data.ten_length - model.tendon_lengthspring[:, 1], 0)


def test_plant_description(straight):
    motors = _motors(straight)
    for i, (body, direction, gain) in enumerate(motors):
        e = (H[i] - E[i]) / np.linalg.norm(H[i] - E[i])
        assert body == f"spindle_{CABLES[i]}" and gain == R_SPINDLE
        np.testing.assert_allclose(direction, e, rtol=XML_RTOL, atol=0)
        # the spindle rests on the cable's straight continuation beyond the pulley, d from it
        # H + D e from rounded figures: |H| ~ 0.1 m, so 1e-11 relative of it
        np.testing.assert_allclose(straight.body(body).pos, H[i] + D[i] * e, rtol=0, atol=2e-12)
        # the cable starts on its motor's body and runs spindle -> pulley -> insertion
        adr = straight.tendon_adr[i]
        sites = [straight.site(straight.wrap_objid[adr + j]) for j in range(straight.tendon_num[i])]
        assert [s.name for s in sites] == [f"spool_{CABLES[i]}", f"pulley_{CABLES[i]}",
                                           f"ins_{CABLES[i]}"]
        assert sites[0].bodyid[0] == straight.body(body).id
    primary = straight.numeric("eyesim:primary_motors").data
    np.testing.assert_allclose(primary, THETA0, rtol=XML_RTOL, atol=0)
    # the rest lengths are computed from the coordinates; the rounded table agrees to 5 um
    np.testing.assert_allclose(straight.tendon_lengthspring[:, 1], L0, rtol=XML_RTOL, atol=0)
    np.testing.assert_allclose(L0, L0_ROUNDED, rtol=0, atol=5e-6)
    np.testing.assert_allclose(straight.tendon_stiffness, K / L0, rtol=XML_RTOL)
    assert np.array_equal(straight.tendon_lengthspring[:, 0], np.zeros(6))
    # physics options as eye3: 1 ms, implicitfast, gravity and contacts off
    assert straight.opt.timestep == 0.001
    assert straight.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert not straight.opt.gravity.any()
    assert straight.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    np.testing.assert_array_equal(straight.body("eyeball").inertia, [4.759e-4, 4.316e-4, 3.956e-4])
    np.testing.assert_array_equal(straight.dof_damping, [0.04, 0.04, 0.04])
    assert straight.geom("globe").size[0] == RADIUS


def test_straight_primary_holds_with_reference_tensions(straight):
    data = mujoco.MjData(straight)
    _pose(straight, data, THETA0)
    # the keyframe "primary" is the same state
    key = mujoco.MjData(straight)
    mujoco.mj_resetDataKeyframe(straight, key, straight.key("primary").id)
    # both from rounded figures (XML_RTOL), coordinates up to 0.15 m: 2e-12 m
    np.testing.assert_allclose(key.mocap_pos, data.mocap_pos, rtol=0, atol=2e-12)
    assert np.array_equal(key.qpos, [1.0, 0.0, 0.0, 0.0])
    # at rest the passive force is the cables' alone (no damping at qvel = 0)
    assert np.array_equal(data.qfrc_passive, data.qfrc_spring)
    assert np.abs(data.qfrc_passive).max() < 1e-9
    force, torque = cable_law(np.zeros(3), THETA0)
    assert np.abs(torque).max() < 1e-13
    np.testing.assert_allclose(_tensions(straight, data), force, rtol=0, atol=1e-6)
    np.testing.assert_allclose(force, TENSION0_ROUNDED, rtol=0, atol=1e-3)


def test_cable_torque_matches_the_law_anywhere(straight):
    """Away from primary, MuJoCo's cable torque is the straight-path law's (eye-frame dofs)."""
    data = mujoco.MjData(straight)
    rng = np.random.default_rng(1)
    for _ in range(5):
        rv, theta = rng.uniform(-0.3, 0.3, 3), THETA0 + rng.uniform(-0.3, 0.3, 6)
        _pose(straight, data, theta, rv)
        force, torque = cable_law(rv, theta)
        # the tension is k / l0 times the stretch (about a third of the 0.15 m length): the
        # XML's 12-digit figures (XML_RTOL) give it up to ~3e-11 relative (5e-11 allowed), and
        # 1e-11 N m the torque that such tensions (< 10 N) make on a 0.04 m lever arm
        np.testing.assert_allclose(_tensions(straight, data), force, rtol=5e-11, atol=1e-12)
        # a ball joint's dofs are angular velocities in the eyeball's frame
        rot = Rotation.from_rotvec(rv).as_matrix()
        np.testing.assert_allclose(data.qfrc_spring, rot.T @ torque, rtol=0, atol=1e-11)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_simulated_equilibrium_is_the_cable_laws(straight, seed):
    theta = THETA0 + np.random.default_rng(seed).uniform(-0.2, 0.2, 6)
    data = mujoco.MjData(straight)
    _pose(straight, data, theta)
    for _ in range(20):  # hold the spindles; 1 s chunks until the eye is still
        mujoco.mj_step(straight, data, nstep=1000)
        if np.abs(data.qvel).max() < 1e-9:
            break
    simulated = Rotation.from_quat(data.qpos, scalar_first=True).as_rotvec()
    sol = root(lambda rv: cable_law(rv, theta)[1], np.zeros(3), tol=1e-14)
    assert sol.success and np.abs(cable_law(sol.x, theta)[1]).max() < 1e-12
    assert np.degrees(np.linalg.norm(sol.x)) > 1.0  # the perturbation did move the eye
    err_deg = np.degrees(np.linalg.norm(
        (Rotation.from_rotvec(simulated) * Rotation.from_rotvec(sol.x).inv()).as_rotvec()))
    assert err_deg < 0.05, (np.degrees(simulated), np.degrees(sol.x))


def test_slack_cable_exerts_exactly_nothing(straight):
    data = mujoco.MjData(straight)
    lr = CABLES.index("LR")
    theta = THETA0.copy()
    theta[lr] = -0.5  # the LR spindle unwound: LR is 12 mm shorter than its rest length
    _pose(straight, data, theta, (0.0, 0.05, -0.1))
    assert data.ten_length[lr] < straight.tendon_lengthspring[lr, 1] - 0.01
    # without LR's spring the passive force is bit-identical: LR contributes exactly 0.0
    others = straight.__copy__()
    others.tendon_stiffness[lr] = 0.0
    without = mujoco.MjData(others)
    without.qpos[:], without.mocap_pos[:] = data.qpos, data.mocap_pos
    mujoco.mj_forward(others, without)
    assert np.array_equal(without.qfrc_spring, data.qfrc_spring)
    # and LR alone (every other spring removed) exerts exactly zero
    only = straight.__copy__()
    only.tendon_stiffness[:] = 0.0
    only.tendon_stiffness[lr] = straight.tendon_stiffness[lr]
    alone = mujoco.MjData(only)
    alone.qpos[:], alone.mocap_pos[:] = data.qpos, data.mocap_pos
    mujoco.mj_forward(only, alone)
    assert np.array_equal(alone.qfrc_spring, np.zeros(3)) and not alone.qfrc_passive.any()
    # a taut LR, by contrast, pulls
    _pose(only, alone, THETA0, (0.0, 0.05, -0.1))
    assert np.abs(alone.qfrc_spring).max() > 1e-3


def test_path_length_grows_by_r_theta(straight, wrapped):
    rng = np.random.default_rng(3)
    for model in (straight, wrapped):
        data = mujoco.MjData(model)
        for rv in (np.zeros(3), rng.uniform(-0.4, 0.4, 3)):
            _pose(model, data, np.zeros(6), rv)
            base = data.ten_length.copy()
            if model is straight:  # the straight path: |H - R E| + d
                rot = Rotation.from_rotvec(rv).as_matrix()
                # from the XML's rounded spindle positions (XML_RTOL of ~0.15 m): 2e-12 m
                np.testing.assert_allclose(base, np.linalg.norm(H - E @ rot.T, axis=1) + D,
                                           rtol=0, atol=2e-12)
            for theta in (-1.5, -0.3, 0.7, 2.0, 3.5):  # d + r theta > 0 down to -1.66 rad
                _pose(model, data, np.full(6, theta), rv)
                np.testing.assert_allclose(data.ten_length - base, R_SPINDLE * theta,
                                           rtol=0, atol=1e-12)


def _path(model, data, i):
    adr, num = data.ten_wrapadr[i], data.ten_wrapnum[i]
    return (data.wrap_xpos.reshape(-1, 3)[adr:adr + num].copy(),
            data.wrap_obj.ravel()[adr:adr + num].copy())


def _segment_clearance(p, q) -> float:
    """The closest approach of the straight segment p-q to the globe centre."""
    t = np.clip(-p @ (q - p) / ((q - p) @ (q - p)), 0.0, 1.0)
    return float(np.linalg.norm(p + t * (q - p)))


def test_wrapped_lr_goes_around_the_globe(straight, wrapped):
    lr = CABLES.index("LR")
    ds, dw = mujoco.MjData(straight), mujoco.MjData(wrapped)
    # the straight LR passes 29 mm from the centre, through the 39.5 mm globe
    _pose(straight, ds, THETA0)
    pts, _ = _path(straight, ds, lr)
    assert _segment_clearance(pts[-2], pts[-1]) < 0.030
    for rv in ((0, 0, 0), (0, 0, 0.5), (0, 0, -0.5), (0, 0.5, 0), (0, -0.5, 0), (0.1, 0.3, 0.3)):
        _pose(wrapped, dw, THETA0, rv)
        pts, obj = _path(wrapped, dw, lr)
        assert np.all(np.linalg.norm(pts, axis=1) >= RADIUS - 1e-9)
        on = np.flatnonzero(obj == wrapped.geom("globe").id)
        if rv == (0, 0, 0):
            assert on.size == 2  # LR wraps the globe at primary
        np.testing.assert_allclose(np.linalg.norm(pts[on], axis=1), RADIUS, rtol=0, atol=1e-9)
        for j in range(len(pts) - 1):
            if j in on and j + 1 in on:
                continue  # the arc on the sphere between the two tangent points
            assert _segment_clearance(pts[j], pts[j + 1]) >= RADIUS - 1e-9, (rv, j)


def test_wrap_variant_differs_only_in_wrapping(straight, wrapped):
    same = ["body_pos", "body_quat", "body_mass", "body_inertia", "body_mocapid", "jnt_type",
            "dof_damping", "geom_size", "geom_type", "tendon_stiffness", "tendon_lengthspring",
            "tendon_damping", "sensor_type", "sensor_objid", "key_qpos", "key_mquat", "text_data"]
    for name in same:
        assert np.array_equal(getattr(straight, name), getattr(wrapped, name)), name
    for name in ("timestep", "integrator", "gravity", "disableflags"):
        assert np.array_equal(getattr(straight.opt, name), getattr(wrapped.opt, name)), name
    for i in range(straight.nsite):  # the wrap model adds only the side sites
        s = straight.site(i)
        w = wrapped.site(s.name)
        assert np.array_equal(s.pos, w.pos) and s.bodyid == w.bodyid
    assert wrapped.nsite == straight.nsite + 6
    # each wrapped tendon is the straight one with the globe inserted before the insertion
    for i in range(6):
        a, b = straight.tendon_adr[i], wrapped.tendon_adr[i]
        assert list(wrapped.wrap_type[b:b + 4]) == [mujoco.mjtWrap.mjWRAP_SITE] * 2 + [
            mujoco.mjtWrap.mjWRAP_SPHERE, mujoco.mjtWrap.mjWRAP_SITE]
        names = [straight.site(j).name for j in straight.wrap_objid[a:a + 3]]
        assert names == [wrapped.site(j).name for j in wrapped.wrap_objid[[b, b + 1, b + 3]]]
        assert wrapped.wrap_objid[b + 2] == wrapped.geom("globe").id
        assert wrapped.site(int(wrapped.wrap_prm[b + 2])).name == f"side_{CABLES[i]}"


def test_wrapped_primary_keyframe_holds_primary(straight, wrapped):
    """With wrapping the reference angles leave a net torque at primary; the wrapping model's
    own primary angles (the reference plus an antagonist-pair correction) cancel it."""
    dw = mujoco.MjData(wrapped)
    _pose(wrapped, dw, THETA0)
    assert np.abs(dw.qfrc_spring).max() > 0.05  # N m: wrapping LR unbalances the reference
    theta_w = wrapped.numeric("eyesim:primary_motors").data.copy()
    mujoco.mj_resetDataKeyframe(wrapped, dw, wrapped.key("primary").id)
    keyed = dw.mocap_pos.copy()
    _pose(wrapped, dw, theta_w)
    # both from rounded figures (XML_RTOL), coordinates up to 0.15 m: 2e-12 m
    np.testing.assert_allclose(keyed, dw.mocap_pos, rtol=0, atol=2e-12)
    assert np.abs(dw.qfrc_passive).max() < 1e-9
    assert _tensions(wrapped, dw).min() > 4.0  # every cable stays taut
    # the correction is differential within each antagonist pair: pair sums are kept
    for a, b in (("IR", "SR"), ("LR", "MR"), ("SO", "IO")):
        i, j = CABLES.index(a), CABLES.index(b)
        # each angle (~2 rad) is written to 12 significant digits (5e-12 rad): 2e-11 for a sum
        assert abs(theta_w[i] + theta_w[j] - THETA0[i] - THETA0[j]) < 2e-11


def test_generated_files_are_current():
    spec = importlib.util.spec_from_file_location("eye6_generate", DIR / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for fname, wrap in gen.FILES.items():
        _assert_same_xml((DIR / fname).read_text(), gen.model_xml(wrap), fname)


_NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def _assert_same_xml(have: str, want: str, fname: str) -> None:
    """The same text, except that numbers may differ in their 12th significant digit.

    generate.py writes 12 significant digits so that its text is the same on every CPU; a
    figure whose full-precision value lies within a few ulp of a rounding boundary can still
    round the other way on another libm, so the numbers are compared with XML_RTOL."""
    assert _NUMBER.split(have) == _NUMBER.split(want), f"{fname}: run generate.py (text)"
    a = np.array(_NUMBER.findall(have), dtype=float)
    b = np.array(_NUMBER.findall(want), dtype=float)
    assert a.shape == b.shape, f"{fname}: run generate.py"
    np.testing.assert_allclose(a, b, rtol=XML_RTOL, atol=0, err_msg=f"{fname}: run generate.py")


def test_same_xml_sees_a_changed_figure():
    xml = (DIR / "eye6.xml").read_text()
    _assert_same_xml(xml, xml.replace('mass="0.696"', 'mass="0.6960000000001"'), "eye6.xml")
    for changed in (xml.replace('mass="0.696"', 'mass="0.697"'),
                    xml.replace('mass="0.696"', 'mass="0.696" '),
                    xml.replace('damping="0.04"', 'damping="0.04 0"')):
        with pytest.raises(AssertionError):
            _assert_same_xml(xml, changed, "eye6.xml")


def test_mass_does_not_enter_the_rotation(straight):
    """The ball joint is at the centre of mass and gravity is off: the mass is irrelevant."""
    xml = (DIR / "eye6.xml").read_text()
    assert xml.count('mass="0.696"') == 1
    heavy = mujoco.MjModel.from_xml_string(xml.replace('mass="0.696"', 'mass="7.0"'))
    a, b = mujoco.MjData(straight), mujoco.MjData(heavy)
    for m, d in ((straight, a), (heavy, b)):
        _pose(m, d, THETA0 + 0.1, (0.1, -0.2, 0.3))
        d.qvel[:] = (1.0, -2.0, 3.0)
        mujoco.mj_step(m, d, nstep=50)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)


@pytest.mark.parametrize("name", ["eye6.xml", "eye6_wrap.xml"])
def test_named_elements_defaults_and_scene(name):
    model = mujoco.MjModel.from_xml_path(str(DIR / name))
    for sensor in ["eye_quat", "eye_angvel"] + [f"len_{c}" for c in CABLES]:
        assert model.sensor(sensor).id >= 0
    assert model.joint("eye").type == mujoco.mjtJoint.mjJNT_BALL
    assert model.geom("line_of_sight").bodyid == model.body("eyeball").id
    assert model.site("gaze").bodyid == model.body("eyeball").id
    root = ET.parse(DIR / name).getroot()
    (top,) = root.findall("default")
    assert not top.attrib and [c.get("class") for c in top] == ["eye6"]
    for el in root.find("worldbody"):
        assert (el.get("childclass") if el.tag == "body" else el.get("class")) is not None
    assert model.nlight == 0 and model.ncam == 0
    scene_file = DIR / ("scene.xml" if name == "eye6.xml" else "scene_wrap.xml")
    assert re.search(rf'<include file="{name}"/>', scene_file.read_text())
    scene = mujoco.MjModel.from_xml_path(str(scene_file))
    assert scene.nlight >= 1
    assert {scene.camera(i).name for i in range(scene.ncam)} == {"side", "front"}
    assert np.array_equal(scene.tendon_stiffness, model.tendon_stiffness)
    assert np.array_equal(scene.wrap_objid, model.wrap_objid)
