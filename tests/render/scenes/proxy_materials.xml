<mujoco model="proxy_materials">
  <!-- Proxy-renderer fidelity scene, part 3: strong specular highlights (two shininess
       values, a non-default headlight specular), emission, geom rgba overriding a textured
       material's rgba, and two cameras closer to a wall / the floor than the near plane
       (0.02 x extent 5 = 0.1 m), so that the near plane visibly cuts them. -->
  <statistic extent="5" center="0 0 0.5"/>
  <visual>
    <headlight ambient="0.1 0.1 0.1" diffuse="0.25 0.25 0.25" specular="0.8 0.7 0.6"/>
    <map znear="0.02"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="tiles" type="2d" builtin="checker" rgb1="0.85 0.85 0.8" rgb2="0.35 0.3 0.3"
             width="32" height="32"/>
    <texture name="stripes" type="2d" builtin="gradient" rgb1="1 1 1" rgb2="0.3 0.3 0.3"
             width="16" height="16"/>
    <material name="tiles" texture="tiles" texrepeat="4 4" specular="0.6" shininess="0.3"/>
    <material name="shiny" rgba="0.6 0.2 0.2 1" specular="1" shininess="0.9"/>
    <material name="soft" rgba="0.2 0.3 0.6 1" specular="1" shininess="0.1"/>
    <material name="tinted" texture="stripes" rgba="0.9 0.6 0.2 1"/>
    <material name="glow" rgba="0.3 0.8 0.3 1" emission="0.6"/>
  </asset>
  <worldbody>
    <light name="spot" pos="-0.3 -1.2 2.2" dir="0.15 0.5 -1" cutoff="50" exponent="2"
           diffuse="0.5 0.5 0.5" specular="0.9 0.9 0.9" castshadow="false"/>
    <light name="sun" directional="true" dir="0.5 0.3 -1" diffuse="0.3 0.3 0.3"
           specular="0.6 0.6 0.6" castshadow="false"/>
    <camera name="view" pos="0 -2.6 1.3" xyaxes="1 0 0 0 0.45 0.9" fovy="55"/>
    <camera name="wall" pos="1.04 -0.75 0.45" xyaxes="0.884 -0.32 0.342 -0.321 0.116 0.94"
            fovy="80"/>
    <camera name="graze" pos="-0.6 -1.8 0.04" xyaxes="0.94 0.089 0.332 -0.342 0.244 0.911"
            fovy="80"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="tiles"/>
    <geom name="shiny" type="sphere" pos="-0.6 0 0.35" size="0.35" material="shiny"/>
    <geom name="soft" type="sphere" pos="0.2 0.5 0.35" size="0.35" material="soft"/>
    <geom name="tinted_geom" type="box" pos="-0.2 -0.7 0.2" size="0.2 0.2 0.2" material="tinted"
          rgba="0.2 0.8 0.9 1"/>
    <geom name="tinted_mat" type="box" pos="0.5 -0.5 0.2" size="0.2 0.2 0.2" material="tinted"/>
    <geom name="glow" type="cylinder" pos="-1.2 0.6 0.3" size="0.2 0.3" material="glow"/>
    <geom name="block" type="box" pos="1.5 -0.3 0.5" size="0.4 0.6 0.5" material="tiles"/>
  </worldbody>
</mujoco>
