<!--
  eye6_wrap: the six-cable biomimetic eye (the paper's future-work plant: six motors, each winding
  one elastic, tension-only cable that pulls the globe; no antagonist pairs are built in).
  Cables wrap the globe sphere between the pulley and the insertion.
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
<mujoco model="eye6_wrap">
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
        <geom type="sphere" size="0.0395" rgba="0.95 0.95 0.92 0.6"/>
      </default>
      <default class="gaze">
        <geom type="capsule" size="0.0015" fromto="0.0395 0 0 0.075 0 0" rgba="0.1 0.3 0.9 1"/>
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
      <joint name="eye" type="ball" damping="0.04"/>
      <inertial pos="0 0 0" mass="0.696" diaginertia="0.0004759 0.0004316 0.0003956"/>
      <geom name="globe" class="globe"/>
      <geom name="line_of_sight" class="gaze"/>
      <site name="gaze" pos="0.0395 0 0" size="0.003" rgba="0.1 0.3 0.9 1" group="1"/>
      <!-- cable insertions E at primary (eye frame = head frame) -->
      <site name="ins_IR" class="insertion" pos="-0.002 -0.0014 -0.04"/>
      <site name="ins_MR" class="insertion" pos="0.0077 0.0393 0"/>
      <site name="ins_SR" class="insertion" pos="-0.002 0.0008 0.04"/>
      <site name="ins_LR" class="insertion" pos="0.0077 -0.0393 0"/>
      <site name="ins_IO" class="insertion" pos="-0.0112 -0.0014 -0.0383"/>
      <site name="ins_SO" class="insertion" pos="-0.0118 -0.0012 0.0381"/>
      <!-- side sites: which side of the globe each cable wraps (generate.py, side_sites) -->
      <site name="side_IR" class="side" pos="-0.010247355428 0.00096979824143 -0.0583490676712"/>
      <site name="side_MR" class="side" pos="0.00918062293436 0.0585343777888 7.26595779016e-05"/>
      <site name="side_SR" class="side" pos="-0.00786439470402 0.00317852313173 0.058639669053"/>
      <site name="side_LR" class="side" pos="-0.0141120437479 -0.0575371620191 0.00094218259906"/>
      <site name="side_IO" class="side" pos="-0.018542754498 -0.00338651060897 -0.0561717037442"/>
      <site name="side_SO" class="side" pos="-0.0191966117556 -0.0029057197046 0.0559786511994"/>
    </body>

    <!-- head points H: fixed pulleys -->
    <site name="pulley_IR" class="pulley" pos="-0.1001 0.0407 -0.0078"/>
    <site name="pulley_MR" class="pulley" pos="-0.1001 0.0516 0.0035"/>
    <site name="pulley_SR" class="pulley" pos="-0.1001 0.0407 0.0149"/>
    <site name="pulley_LR" class="pulley" pos="-0.1001 0.0296 0.0035"/>
    <site name="pulley_IO" class="pulley" pos="0.045 0.0375 -0.062"/>
    <site name="pulley_SO" class="pulley" pos="0.045 0.0375 0.062"/>

    <!-- motor spindles (mocap; rest position H + d e, motor angle 0) -->
    <body name="spindle_IR" mocap="true" childclass="eye6" pos="-0.135291961759 0.0558027685023 0.00375128612286">
      <geom class="spindle"/>
      <site name="spool_IR" class="spindle"/>
    </body>
    <body name="spindle_MR" mocap="true" childclass="eye6" pos="-0.139821476461 0.0561322278337 0.00478965832666">
      <geom class="spindle"/>
      <site name="spool_MR" class="spindle"/>
    </body>
    <body name="spindle_SR" mocap="true" childclass="eye6" pos="-0.136153706342 0.0553640456987 0.00567524944767">
      <geom class="spindle"/>
      <site name="spool_SR" class="spindle"/>
    </body>
    <body name="spindle_LR" mocap="true" childclass="eye6" pos="-0.13379130447 0.0511336816138 0.00459387352175">
      <geom class="spindle"/>
      <site name="spool_LR" class="spindle"/>
    </body>
    <body name="spindle_IO" mocap="true" childclass="eye6" pos="0.0954963743432 0.0724521167607 -0.083294734376">
      <geom class="spindle"/>
      <site name="spool_IO" class="spindle"/>
    </body>
    <body name="spindle_SO" mocap="true" childclass="eye6" pos="0.0957367878837 0.0720689030123 0.0833487540567">
      <geom class="spindle"/>
      <site name="spool_SO" class="spindle"/>
    </body>
  </worldbody>

  <!-- cables: spindle -> pulley H -> insertion E; stiffness k / l0 (N/m), dead band [0, l0] -->
  <tendon>
    <spatial name="IR" class="cable" stiffness="132.010817813" springlength="0 0.151502735392">
      <site site="spool_IR"/>
      <site site="pulley_IR"/>
      <geom geom="globe" sidesite="side_IR"/>
      <site site="ins_IR"/>
    </spatial>
    <spatial name="MR" class="cable" stiffness="134.629470278" springlength="0 0.148555884226">
      <site site="spool_MR"/>
      <site site="pulley_MR"/>
      <geom geom="globe" sidesite="side_MR"/>
      <site site="ins_MR"/>
    </spatial>
    <spatial name="SR" class="cable" stiffness="134.374618954" springlength="0 0.14883763136">
      <site site="spool_SR"/>
      <site site="pulley_SR"/>
      <geom geom="globe" sidesite="side_SR"/>
      <site site="ins_SR"/>
    </spatial>
    <spatial name="LR" class="cable" stiffness="119.057862234" springlength="0 0.167985546059">
      <site site="spool_LR"/>
      <site site="pulley_LR"/>
      <geom geom="globe" sidesite="side_LR"/>
      <site site="ins_LR"/>
    </spatial>
    <spatial name="IO" class="cable" stiffness="145.622061175" springlength="0 0.137341827458">
      <site site="spool_IO"/>
      <site site="pulley_IO"/>
      <geom geom="globe" sidesite="side_IO"/>
      <site site="ins_IO"/>
    </spatial>
    <spatial name="SO" class="cable" stiffness="145.171895647" springlength="0 0.13776771262">
      <site site="spool_SO"/>
      <site site="pulley_SO"/>
      <geom geom="globe" sidesite="side_SO"/>
      <site site="ins_SO"/>
    </spatial>
  </tendon>

  <!-- eyesim's plant description: one linear motor per cable, in the order of every motor
       array: "<mocap body> linear <direction e> <gain r, m/rad>" (the spindle moves by
       r * theta along e). A motor's cable is the spatial tendon that starts on its body.
       eyesim:primary_motors: the motor angles (rad) that hold the eye at primary.
       With wrapping they are not the straight model's reference angles: the
       antagonist-pair correction of generate.py, wrapped_primary_angles.
       eyesim:nominal_antagonists: anatomy's pairs, for the analysis of emergent pairing only
       (nothing in the model or the task couples them). -->
  <custom>
    <text name="eyesim:motor:IR" data="spindle_IR linear -0.879799043985 0.377569212556 0.288782153072 0.024"/>
    <text name="eyesim:motor:MR" data="spindle_MR linear -0.993036911532 0.113305695843 0.0322414581666 0.024"/>
    <text name="eyesim:motor:SR" data="spindle_SR linear -0.901342658549 0.366601142468 -0.230618763808 0.024"/>
    <text name="eyesim:motor:LR" data="spindle_LR linear -0.842282611744 0.538342040345 0.0273468380436 0.024"/>
    <text name="eyesim:motor:IO" data="spindle_IO linear 0.776867297587 0.537724873241 -0.327611298093 0.024"/>
    <text name="eyesim:motor:SO" data="spindle_SO linear 0.780565967441 0.531829277112 0.328442370103 0.024"/>
    <text name="eyesim:nominal_antagonists" data="MR LR SR IR SO IO"/>
    <numeric name="eyesim:primary_motors" data="2.00284624836 2.27654061433 1.99715380063 1.72345943444 1.97136780415 2.02863224499"/>
  </custom>

  <sensor>
    <tendonpos name="len_IR" tendon="IR"/>
    <tendonpos name="len_MR" tendon="MR"/>
    <tendonpos name="len_SR" tendon="SR"/>
    <tendonpos name="len_LR" tendon="LR"/>
    <tendonpos name="len_IO" tendon="IO"/>
    <tendonpos name="len_SO" tendon="SO"/>
    <!-- the eye's orientation and head-frame angular velocity, sampled by mujoco.rollout -->
    <framequat name="eye_quat" objtype="body" objname="eyeball"/>
    <frameangvel name="eye_angvel" objtype="body" objname="eyeball"/>
  </sensor>

  <!-- primary position: eye at identity, spindles at the primary motor angles -->
  <keyframe>
    <key name="primary" qpos="1 0 0 0" qvel="0 0 0"
         mpos="-0.177582414909 0.073951882443 0.0176325561678
              -0.194078009117 0.0623229082758 0.00655123406222
              -0.179356584331 0.0729358584586 -0.00537869792762
              -0.168630662398 0.0734011376552 0.00572502150643
              0.132252162629 0.097893400823 -0.0987949511441
              0.133740338865 0.0979621675014 0.0993396848394"
         mquat="1 0 0 0 1 0 0 0 1 0 0 0 1 0 0 0 1 0 0 0 1 0 0 0"/>
  </keyframe>
</mujoco>
