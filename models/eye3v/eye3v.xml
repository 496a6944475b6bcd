<!--
  eye3v: eye3 with muscle viscosity. models/eye3/eye3.xml with one physical change: the
  horizontal strings MR and LR are viscous (tendon damping 4.5 N s/m, a force opposing the
  string's rate of lengthening), so that the plant's horizontal step-response time constant is
  ~200 ms like its vertical one, in the human orbit's 150-250 ms (Robinson 1964). Every other
  number is eye3's, but for the lower end of MR's and LR's dead band (1e-6 m, not 0: it keeps
  their damping linear, below). tests/test_eye3v.py compares every compiled array with eye3's
  and checks that the static equilibria are the same. Why, the figures and the measured time
  constants: models/eye3v/README.md. Frame, units, string law and motors:
  models/eye3/README.md. Lights, cameras and <visual> are in scene.xml, which includes this file.

  Frame: head-fixed Listing frame, x forward (primary line of sight), y left, z up, eye centre at
  the origin. SI units (m, kg, s, rad). Gravity off.

  Motors are ideal position servos: each rod is a mocap body whose orientation IS the motor
  command, so a saccade is a mocap_quat control sequence (mujoco.rollout, mjSTATE_MOCAP_QUAT).
  Strings are tension-only spatial tendons: springlength="0 L0" (MR, LR: "1e-6 L0") is a dead
  band, so a string's spring pulls with k (L - L0) when L > L0 and exerts nothing when slack.
  The viscous force of MR and LR, -4.5 dL/dt N, is linear and acts whenever the eye's rotation
  lengthens or shortens them (MuJoCo's tendon velocity sees the eye's motion, not the mocap
  rods').
-->
<mujoco model="eye3v">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <!-- every default lives in the model-named class "eye3v", so that nothing leaks into a file
       that includes this one; bodies take it through childclass, world sites through class -->
  <default>
    <default class="eye3v">
      <site size="0.004" group="2"/>
      <geom contype="0" conaffinity="0" group="1"/>
      <default class="globe">
        <geom type="sphere" size="0.0753076" rgba="0.95 0.95 0.92 0.6"/>
      </default>
      <default class="gaze">
        <geom type="capsule" size="0.003" fromto="0.0753076 0 0 0.14 0 0" rgba="0.1 0.3 0.9 1"/>
      </default>
      <default class="rod">
        <geom type="capsule" size="0.006" rgba="0.3 0.3 0.3 1"/>
      </default>
      <default class="tip">
        <site type="sphere" size="0.006" rgba="0.9 0.5 0.1 1"/>
      </default>
      <default class="pulley">
        <site type="sphere" size="0.008" rgba="0.4 0.4 0.8 1"/>
      </default>
      <default class="insertion">
        <site type="sphere" size="0.004" rgba="0.8 0.1 0.1 1"/>
      </default>
      <default class="string">
        <tendon width="0.0015" rgba="0.85 0.15 0.15 1"/>
        <default class="horizontal_string">
          <!-- MR, LR: k = 25 N/m, L0 = 0.24 m; muscle viscosity 4.5 N s/m, eye3v's change:
               2 x 4.5 x (0.0749 m moment arm)^2 = 0.0505 N m s/rad added to the joint's 0.02
               about z, b/K = 0.0705 / 0.354 = 0.199 s; MR and LR have no moment arm about x or
               y at primary, so torsion and vertical keep eye3's damping. The dead band starts
               at 1e-6 m, not 0 (no string is ever that short, so the spring is eye3's): with
               "0 L0" MuJoCo >= 4.1 makes a damped string a pull-only "cable" whose damping
               saturates at the spring force, and earlier versions a linear damper; "1e-6 L0"
               is the linear damper F = -d dL/dt in every version (models/eye3v/README.md) -->
          <tendon stiffness="25.0" springlength="1e-6 0.24" damping="4.5"/>
        </default>
        <default class="vertical_string">
          <!-- SO, IR, SR, IO: k = 16.6667 N/m, L0 = 0.36 m -->
          <tendon stiffness="16.6667" springlength="0 0.36"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- the eyeball: a free rotation about its centre -->
    <body name="eyeball" pos="0 0 0" childclass="eye3v">
      <joint name="eye" type="ball" damping="0.02"/>
      <inertial pos="0 0 0" mass="0.248" diaginertia="4.759e-5 4.316e-5 3.956e-5"/>
      <geom name="globe" class="globe"/>
      <geom name="line_of_sight" class="gaze"/>
      <site name="gaze" pos="0.0753076 0 0" size="0.005" rgba="0.1 0.3 0.9 1" group="1"/>
      <!-- string insertions on the globe, at primary position (eye frame = head frame) -->
      <site name="ins_MR" class="insertion" pos="0.0070 0.07498 0"/>
      <site name="ins_LR" class="insertion" pos="0.0070 -0.07498 0"/>
      <site name="ins_SO" class="insertion" pos="0.0070 0.05302 0.05302"/>
      <site name="ins_IR" class="insertion" pos="0.0070 0.05302 -0.05302"/>
      <site name="ins_SR" class="insertion" pos="0.0070 -0.05302 0.05302"/>
      <site name="ins_IO" class="insertion" pos="0.0070 -0.05302 -0.05302"/>
    </body>

    <!-- motor rods (mocap: orientation = motor command; angle 0 at rest) -->
    <body name="rod_H" mocap="true" childclass="eye3v" pos="-0.323 0 0">
      <geom class="rod" fromto="0 -0.14 0 0 0.14 0"/>
      <site name="tip_MR" class="tip" pos="0 0.14 0"/>
      <site name="tip_LR" class="tip" pos="0 -0.14 0"/>
    </body>
    <body name="rod_R" mocap="true" childclass="eye3v" pos="-0.436 -0.0835 0">
      <geom class="rod" fromto="0 0 -0.10 0 0 0.10"/>
      <site name="tip_SO" class="tip" pos="0 0 0.10"/>
      <site name="tip_IR" class="tip" pos="0 0 -0.10"/>
    </body>
    <body name="rod_L" mocap="true" childclass="eye3v" pos="-0.436 0.0835 0">
      <geom class="rod" fromto="0 0 -0.10 0 0 0.10"/>
      <site name="tip_SR" class="tip" pos="0 0 0.10"/>
      <site name="tip_IO" class="tip" pos="0 0 -0.10"/>
    </body>

    <!-- fixed via points shared by the top-tip and bottom-tip strings -->
    <site name="pulley_upper" class="pulley" pos="-0.2055 0 0.0525"/>
    <site name="pulley_lower" class="pulley" pos="-0.2055 0 -0.0525"/>
  </worldbody>

  <tendon>
    <spatial name="MR" class="horizontal_string">
      <site site="tip_MR"/>
      <site site="ins_MR"/>
    </spatial>
    <spatial name="LR" class="horizontal_string">
      <site site="tip_LR"/>
      <site site="ins_LR"/>
    </spatial>
    <spatial name="SO" class="vertical_string">
      <site site="tip_SO"/>
      <site site="pulley_upper"/>
      <site site="ins_SO"/>
    </spatial>
    <spatial name="IR" class="vertical_string">
      <site site="tip_IR"/>
      <site site="pulley_lower"/>
      <site site="ins_IR"/>
    </spatial>
    <spatial name="SR" class="vertical_string">
      <site site="tip_SR"/>
      <site site="pulley_upper"/>
      <site site="ins_SR"/>
    </spatial>
    <spatial name="IO" class="vertical_string">
      <site site="tip_IO"/>
      <site site="pulley_lower"/>
      <site site="ins_IO"/>
    </spatial>
  </tendon>

  <!-- eyesim's plant description (eyesim/plant.py, PlantDescription): one text per motor, in
       the order of the motor axis of every array (H, R, L): "<mocap body> rotary <axis>" (the
       body turns by the motor angle about the head-frame axis) or "<mocap body> linear
       <direction> <gain m/rad>" (it moves by gain * angle along the direction). A motor's
       strings are the spatial tendons that start at a site on its body. -->
  <custom>
    <text name="eyesim:motor:H" data="rod_H rotary 0 0 1"/>
    <text name="eyesim:motor:R" data="rod_R rotary 0 1 0"/>
    <text name="eyesim:motor:L" data="rod_L rotary 0 1 0"/>
    <!-- the paper's motor order of the state (eq. 1) and the action (eq. 6) -->
    <text name="eyesim:action_order" data="L H R"/>
  </custom>

  <sensor>
    <tendonpos name="len_MR" tendon="MR"/>
    <tendonpos name="len_LR" tendon="LR"/>
    <tendonpos name="len_SO" tendon="SO"/>
    <tendonpos name="len_IR" tendon="IR"/>
    <tendonpos name="len_SR" tendon="SR"/>
    <tendonpos name="len_IO" tendon="IO"/>
    <!-- the eye's orientation and head-frame angular velocity, sampled by mujoco.rollout -->
    <framequat name="eye_quat" objtype="body" objname="eyeball"/>
    <frameangvel name="eye_angvel" objtype="body" objname="eyeball"/>
  </sensor>

  <!-- primary position: eye at identity, rods at rest (motor angles 0) -->
  <keyframe>
    <key name="primary" qpos="1 0 0 0" qvel="0 0 0"
         mpos="-0.323 0 0  -0.436 -0.0835 0  -0.436 0.0835 0"
         mquat="1 0 0 0  1 0 0 0  1 0 0 0"/>
  </keyframe>
</mujoco>
