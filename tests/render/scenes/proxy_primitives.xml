<mujoco model="proxy_primitives">
  <!-- Proxy-renderer fidelity scene: every primitive type, textured and plain materials,
       a texrepeat plane, an OBJ mesh (meshes/wedge.obj, written by the tests), spot and
       directional lights and a non-default headlight. -->
  <compiler meshdir="meshes" texturedir="textures"/>
  <visual>
    <headlight ambient="0.15 0.12 0.1" diffuse="0.3 0.35 0.3" specular="0.2 0.2 0.25"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="floor_checker" type="2d" builtin="checker" rgb1="0.8 0.7 0.6"
             rgb2="0.2 0.3 0.4" width="64" height="64"/>
    <texture name="grad" type="2d" builtin="gradient" rgb1="0.9 0.2 0.1" rgb2="0.1 0.3 0.9"
             width="32" height="32"/>
    <texture name="photo" type="2d" file="photo.png" colorspace="sRGB"/>
    <texture name="photo_lin" type="2d" file="photo.png" colorspace="linear"/>
    <material name="floor" texture="floor_checker" texrepeat="3 2" specular="0.3"
              shininess="0.2"/>
    <material name="grad" texture="grad" rgba="1 1 1 1" specular="0.1"/>
    <material name="photo" texture="photo" texrepeat="2 1" texuniform="true" emission="0.1"/>
    <material name="photo_lin" texture="photo_lin" shininess="0.8" specular="0.6"/>
    <material name="plain" rgba="0.3 0.7 0.4 1" specular="0.8" shininess="0.9"/>
    <mesh name="wedge" file="wedge.obj"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" dir="-0.3 0.4 -1" diffuse="0.5 0.5 0.45"
           specular="0.3 0.3 0.3" ambient="0.05 0.05 0.05" castshadow="false"/>
    <light name="spot" pos="0.5 -0.5 2" dir="0 0.3 -1" cutoff="35" exponent="8"
           diffuse="0.7 0.6 0.5" attenuation="1 0.1 0.05" castshadow="false"/>
    <camera name="front" pos="0 -3.2 1.6" xyaxes="1 0 0 0 0.45 0.9" fovy="50"/>
    <camera name="low" pos="1.6 -1.2 0.5" xyaxes="0.6 0.8 0 -0.15 0.1 0.98" fovy="70"/>
    <camera name="close" pos="0 -0.35 0.45" xyaxes="1 0 0 0 0.6 0.8" fovy="75"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor"/>
    <geom name="box" type="box" pos="-0.9 0 0.3" size="0.3 0.25 0.3" material="photo"
          euler="0 0 20"/>
    <geom name="ball" type="sphere" pos="0 0.4 0.35" size="0.35" material="grad"/>
    <geom name="can" type="cylinder" pos="0.9 0.2 0.3" size="0.2 0.3" material="photo_lin"/>
    <geom name="pill" type="capsule" pos="0.5 -0.6 0.25" size="0.12 0.2" material="plain"
          euler="90 0 30"/>
    <geom name="egg" type="ellipsoid" pos="-0.4 -0.7 0.2" size="0.25 0.15 0.2" rgba="0.9 0.8 0.2 1"/>
    <geom name="wedge" type="mesh" mesh="wedge" pos="-0.2 1.2 0" material="grad"/>
    <geom name="hidden" type="box" pos="0 0 1.5" size="0.2 0.2 0.2" group="3" rgba="1 0 0 1"/>
  </worldbody>
</mujoco>
