<?xml version="1.0"?>
<robot name="bottle_000">
  <link name="base">
    <inertial>
      <origin xyz="4.33681e-19 -9.75782e-19 0.0804525" rpy="0 0 0" />
      <mass value="0.29622" />
      <inertia ixx="0.000766909" iyy="0.000779242" izz="0.0001709" ixy="1.45643e-21" ixz="8.38085e-21" iyz="-2.75955e-21" />
    </inertial>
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
  <link name="cap">
    <inertial>
      <origin xyz="-3.60532e-19 5.42101e-19 0.00617924" rpy="0 0 0" />
      <mass value="0.0037798" />
      <inertia ixx="2.34324e-07" iyy="2.34324e-07" izz="3.72431e-07" ixy="-2.94748e-24" ixz="-1.27757e-24" iyz="1.42543e-24" />
    </inertial>
    <collision>
      <geometry>
        <mesh filename="meshes/cap_0.obj" />
      </geometry>
    </collision>
  </link>
  <joint name="cap_joint" type="revolute">
    <parent link="base" />
    <child link="cap" />
    <origin xyz="0 0 0.192165" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="0" upper="18.8496" effort="5" velocity="10" />
    <dynamics damping="0.01" />
  </joint>
</robot>
