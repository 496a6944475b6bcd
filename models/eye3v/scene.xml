<!--
  eye3v scene: the eye3v model (eye3v.xml) with a light, two cameras and the visual settings.
  Load this file to view or render the eye; load eye3v.xml for simulation only. Both compile to
  the same physics.
-->
<mujoco model="eye3v scene">
  <include file="eye3v.xml"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <scale framelength="0.05" framewidth="0.003"/>
  </visual>

  <worldbody>
    <light name="key" pos="0.3 0.3 0.6" dir="-0.4 -0.4 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="side" pos="-0.15 -0.9 0.25" xyaxes="1 0 0 0 0.27 0.96" fovy="45"/>
    <camera name="front" pos="0.6 0 0.1" xyaxes="0 1 0 -0.16 0 0.99" fovy="45"/>
  </worldbody>
</mujoco>
