<?xml version="1.0"?>
<robot name="pen_000">
  <link name="base">
    <inertial>
      <origin xyz="-0.00255381 2.03288e-20 0.00629171" rpy="0 0 0" />
      <mass value="0.098649" />
      <inertia ixx="1.28743e-06" iyy="0.000161979" izz="0.000161892" ixy="-4.97452e-22" ixz="-8.03433e-07" iyz="3.9727e-23" />
    </inertial>
    <visual>
      <geometry>
        <mesh filename="meshes/base.obj" />
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="meshes/base_0.obj" />
      </geometry>
    </collision>
    <collision>
      <geometry>
        <mesh filename="meshes/base_1.obj" />
      </geometry>
    </collision>
    <collision>
      <geometry>
        <mesh filename="meshes/base_2.obj" />
      </geometry>
    </collision>
    <collision>
      <geometry>
        <mesh filename="meshes/base_3.obj" />
      </geometry>
    </collision>
  </link>
  <link name="button">
    <inertial>
      <origin xyz="0.00452476 -1.8021e-20 2.43945e-19" rpy="0 0 0" />
      <mass value="0.00135099" />
      <inertia ixx="3.28397e-09" iyy="1.08618e-08" izz="1.08618e-08" ixy="-5.51785e-26" ixz="-6.05356e-25" iyz="2.8896e-26" />
    </inertial>
    <visual>
      <geometry>
        <mesh filename="meshes/button.obj" />
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="meshes/button_0.obj" />
      </geometry>
    </collision>
  </link>
  <joint name="button_joint" type="prismatic">
    <parent link="base" />
    <child link="button" />
    <origin xyz="0.0689243 0 0.00613906" rpy="0 0 0" />
    <axis xyz="-1 0 0" />
    <limit lower="0" upper="0.00431144" effort="5" velocity="10" />
    <dynamics damping="0.05" />
  </joint>
</robot>
