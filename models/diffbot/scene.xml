<!-- diffbot on a floor with a light, for the viewer (see README.md) -->
<mujoco model="diffbot scene">
  <include file="diffbot.xml"/>

  <statistic center="0 0 0.1" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="140" elevation="-25" offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0"
             width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- group 1: not an obstacle for the LIDAR (which reads group 0 only) -->
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" group="1"
          contype="1" conaffinity="1" friction="1.0"/>
  </worldbody>
</mujoco>
