<mujoco model="proxy_variants">
  <!-- Proxy-renderer fidelity scene, part 2: texrepeat / texuniform on every primitive,
       a non-power-of-two RGBA PNG with automatic colour space, two meshes (one textured
       with repeat, one without texture coordinates), default headlight plus one
       directional light. Meshes meshes/wedge.obj and meshes/tetra.obj are written by the
       tests. -->
  <compiler meshdir="meshes" texturedir="textures"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="npot" type="2d" file="npot_rgba.png"/>
    <texture name="photo" type="2d" file="photo.png"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.9 0.9 0.8" rgb2="0.3 0.2 0.2"
             width="32" height="32"/>
    <material name="rep" texture="npot" texrepeat="2 3"/>
    <material name="uni" texture="photo" texrepeat="1.5 2" texuniform="true" specular="0.2"/>
    <material name="floor" texture="checker" texrepeat="0.7 0.7" texuniform="true"/>
    <material name="wall" texture="photo" texrepeat="3 1"/>
    <mesh name="wedge" file="wedge.obj"/>
    <mesh name="tetra" file="tetra.obj"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" dir="0.4 0.5 -1" diffuse="0.6 0.6 0.6"
           castshadow="false"/>
    <camera name="wide" pos="0 -3.5 2.2" xyaxes="1 0 0 0 0.55 0.83" fovy="55"/>
    <camera name="side" pos="3 0.3 1.2" xyaxes="0 1 0 -0.3 0 0.95" fovy="60"/>
    <geom name="floor" type="plane" size="4 4 0.2" material="floor"/>
    <geom name="wall" type="plane" size="3 1.5 0.1" pos="0 2.5 1.5" euler="90 0 0"
          material="wall"/>
    <geom name="box_rep" type="box" pos="-1.2 0 0.4" size="0.4 0.3 0.4" material="rep"/>
    <geom name="box_uni" type="box" pos="-0.3 0.9 0.3" size="0.5 0.2 0.3" material="uni"
          euler="0 0 -25"/>
    <geom name="ball_rep" type="sphere" pos="0 0 0.4" size="0.4" material="rep"/>
    <geom name="egg_uni" type="ellipsoid" pos="1.1 0.8 0.35" size="0.3 0.2 0.35"
          material="uni"/>
    <geom name="can_uni" type="cylinder" pos="1.2 -0.3 0.35" size="0.25 0.35" material="uni"/>
    <geom name="pill_rep" type="capsule" pos="0.4 -1 0.2" size="0.15 0.35" material="rep"
          euler="0 90 20"/>
    <geom name="wedge" type="mesh" mesh="wedge" pos="-1 -1 0" material="rep" euler="0 0 40"/>
    <geom name="tetra" type="mesh" mesh="tetra" pos="0.7 1.5 0" material="uni"/>
  </worldbody>
</mujoco>
