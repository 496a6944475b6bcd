<!--
  eye6_wrap scene: the eye6_wrap model (eye6_wrap.xml) with a light, two cameras and the visual settings.
  Load this file to view or render the eye; load eye6_wrap.xml for simulation only.
-->
<mujoco model="eye6_wrap scene">
  <include file="eye6_wrap.xml"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <scale framelength="0.03" framewidth="0.002"/>
  </visual>

  <worldbody>
    <light name="key" pos="0.2 0.2 0.4" dir="-0.4 -0.4 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="side" pos="-0.03 -0.42 0.09" xyaxes="1 0 0 0 0.21 0.98" fovy="45"/>
    <camera name="front" pos="0.4 0 0.06" xyaxes="0 1 0 -0.15 0 0.99" fovy="45"/>
  </worldbody>
</mujoco>
