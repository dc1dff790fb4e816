<?xml version="1.0"?>
<robot name="shadow">
  <link name="hand_root">
    <inertial>
      <origin xyz="0 0 0" rpy="0 -0 0" />
      <mass value="0.001" />
      <inertia ixx="1e-07" iyy="1e-07" izz="1e-07" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="wrist">
    <inertial>
      <origin xyz="0.003 0 0.016" rpy="1.55378873 -0.00100893545 1.56980441" />
      <mass value="0.3" />
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.57079633 -0 0" />
      <geometry>
        <capsule radius="0.015" length="0.02" />
      </geometry>
    </collision>
  </link>
  <link name="palm">
    <inertial>
      <origin xyz="0.006 0 0.036" rpy="0.167847131 0.0464110399 1.5420568" />
      <mass value="0.3" />
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0.011 0 0.038" rpy="0 -0 0" />
      <geometry>
        <box size="0.064 0.0222 0.098" />
      </geometry>
    </collision>
    <collision>
      <origin xyz="-0.032 0 0.014" rpy="0 -0 0" />
      <geometry>
        <box size="0.022 0.0222 0.05" />
      </geometry>
    </collision>
  </link>
  <link name="ffknuckle">
    <inertial>
      <origin xyz="0 0 0" rpy="2.04775834 0.0113669614 0.00713022505" />
      <mass value="0.008" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="ffproximal">
    <inertial>
      <origin xyz="0 0 0.023" rpy="0 0.0113152965 1.57079633" />
      <mass value="0.014" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.01" length="0.045" />
      </geometry>
    </collision>
  </link>
  <link name="ffmiddle">
    <inertial>
      <origin xyz="0 0 0.011" rpy="0 -0 1.57079633" />
      <mass value="0.012" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00805" length="0.025" />
      </geometry>
    </collision>
  </link>
  <link name="ffdistal">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0.00848651201 1.57079633" />
      <mass value="0.01" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00705" length="0.024" />
      </geometry>
    </collision>
  </link>
  <link name="mfknuckle">
    <inertial>
      <origin xyz="0 0 0" rpy="2.04775834 0.0113669614 0.00713022505" />
      <mass value="0.008" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="mfproximal">
    <inertial>
      <origin xyz="0 0 0.023" rpy="0 0.0113152965 1.57079633" />
      <mass value="0.014" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.01" length="0.045" />
      </geometry>
    </collision>
  </link>
  <link name="mfmiddle">
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 -0 1.57079633" />
      <mass value="0.012" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00805" length="0.025" />
      </geometry>
    </collision>
  </link>
  <link name="mfdistal">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0.00848651201 1.57079633" />
      <mass value="0.01" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00705" length="0.024" />
      </geometry>
    </collision>
  </link>
  <link name="rfknuckle">
    <inertial>
      <origin xyz="0 0 0" rpy="2.04775834 0.0113669614 0.00713022505" />
      <mass value="0.008" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="rfproximal">
    <inertial>
      <origin xyz="0 0 0.023" rpy="0 0.0113152965 1.57079633" />
      <mass value="0.014" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.01" length="0.045" />
      </geometry>
    </collision>
  </link>
  <link name="rfmiddle">
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 -0 1.57079633" />
      <mass value="0.012" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00805" length="0.025" />
      </geometry>
    </collision>
  </link>
  <link name="rfdistal">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0.00848651201 1.57079633" />
      <mass value="0.01" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00705" length="0.024" />
      </geometry>
    </collision>
  </link>
  <link name="lfmetacarpal">
    <inertial>
      <origin xyz="-0.014 0.001 0.014" rpy="-0.220193659 0.0387579145 1.54800654" />
      <mass value="0.075" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="-0.0165 0 0.01" rpy="0 -0 0" />
      <geometry>
        <box size="0.019 0.0222 0.05" />
      </geometry>
    </collision>
  </link>
  <link name="lfknuckle">
    <inertial>
      <origin xyz="0 0 0" rpy="2.04775834 0.0113669614 0.00713022505" />
      <mass value="0.008" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="lfproximal">
    <inertial>
      <origin xyz="0 0 0.023" rpy="0 0.0113152965 1.57079633" />
      <mass value="0.014" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.01" length="0.045" />
      </geometry>
    </collision>
  </link>
  <link name="lfmiddle">
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 -0 1.57079633" />
      <mass value="0.012" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00805" length="0.025" />
      </geometry>
    </collision>
  </link>
  <link name="lfdistal">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0.00848651201 1.57079633" />
      <mass value="0.01" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00705" length="0.024" />
      </geometry>
    </collision>
  </link>
  <link name="thbase">
    <inertial>
      <origin xyz="0 0 0" rpy="0 -0 0" />
      <mass value="0.01" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="thproximal">
    <inertial>
      <origin xyz="0 0 0.017" rpy="0.0003816931 0.00196241955 0.384205434" />
      <mass value="0.016" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.019" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.013" length="0.038" />
      </geometry>
    </collision>
  </link>
  <link name="thhub">
    <inertial>
      <origin xyz="0 0 0" rpy="0 -0 0" />
      <mass value="0.002" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
  </link>
  <link name="thmiddle">
    <inertial>
      <origin xyz="0 0 0.016" rpy="-0.00204208089 -0.0139936311 0.0060142703" />
      <mass value="0.016" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.016" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.011" length="0.032" />
      </geometry>
    </collision>
  </link>
  <link name="thdistal">
    <inertial>
      <origin xyz="0 0 0.016" rpy="-0.0105038154 -0.0939698402 0.0105038154" />
      <mass value="0.016" />
      <inertia ixx="1e-05" iyy="1e-05" izz="1e-05" ixy="0" ixz="0" iyz="0" />
    </inertial>
    <collision>
      <origin xyz="0 0 0.013" rpy="0 -0 0" />
      <geometry>
        <capsule radius="0.00918" length="0.026" />
      </geometry>
    </collision>
  </link>
  <joint name="WRJ1" type="revolute">
    <parent link="hand_root" />
    <child link="wrist" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.489" upper="0.14" effort="10" velocity="5" />
    <dynamics damping="0.5" />
  </joint>
  <joint name="WRJ0" type="revolute">
    <parent link="wrist" />
    <child link="palm" />
    <origin xyz="0 0 0.034" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="-0.698" upper="0.489" effort="10" velocity="5" />
    <dynamics damping="0.5" />
  </joint>
  <joint name="FFJ3" type="revolute">
    <parent link="palm" />
    <child link="ffknuckle" />
    <origin xyz="0.033 0 0.095" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.349" upper="0.349" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="FFJ2" type="revolute">
    <parent link="ffknuckle" />
    <child link="ffproximal" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="FFJ1" type="revolute">
    <parent link="ffproximal" />
    <child link="ffmiddle" />
    <origin xyz="0 0 0.045" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="FFJ0" type="revolute">
    <parent link="ffmiddle" />
    <child link="ffdistal" />
    <origin xyz="0 0 0.025" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="MFJ3" type="revolute">
    <parent link="palm" />
    <child link="mfknuckle" />
    <origin xyz="0.011 0 0.099" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.349" upper="0.349" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="MFJ2" type="revolute">
    <parent link="mfknuckle" />
    <child link="mfproximal" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="MFJ1" type="revolute">
    <parent link="mfproximal" />
    <child link="mfmiddle" />
    <origin xyz="0 0 0.045" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="MFJ0" type="revolute">
    <parent link="mfmiddle" />
    <child link="mfdistal" />
    <origin xyz="0 0 0.025" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="RFJ3" type="revolute">
    <parent link="palm" />
    <child link="rfknuckle" />
    <origin xyz="-0.011 0 0.095" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.349" upper="0.349" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="RFJ2" type="revolute">
    <parent link="rfknuckle" />
    <child link="rfproximal" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="RFJ1" type="revolute">
    <parent link="rfproximal" />
    <child link="rfmiddle" />
    <origin xyz="0 0 0.045" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="RFJ0" type="revolute">
    <parent link="rfmiddle" />
    <child link="rfdistal" />
    <origin xyz="0 0 0.025" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="LFJ4" type="revolute">
    <parent link="palm" />
    <child link="lfmetacarpal" />
    <origin xyz="-0.017 0 0.044" rpy="0 -0 0" />
    <axis xyz="0.57097659 0 0.820966341" />
    <limit lower="0" upper="0.785" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="LFJ3" type="revolute">
    <parent link="lfmetacarpal" />
    <child link="lfknuckle" />
    <origin xyz="-0.017 0 0.044" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.349" upper="0.349" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="LFJ2" type="revolute">
    <parent link="lfknuckle" />
    <child link="lfproximal" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="LFJ1" type="revolute">
    <parent link="lfproximal" />
    <child link="lfmiddle" />
    <origin xyz="0 0 0.045" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="LFJ0" type="revolute">
    <parent link="lfmiddle" />
    <child link="lfdistal" />
    <origin xyz="0 0 0.025" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.571" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="THJ4" type="revolute">
    <parent link="palm" />
    <child link="thbase" />
    <origin xyz="0.034 -0.009 0.029" rpy="0 0.785 0" />
    <axis xyz="0 0 -1" />
    <limit lower="-1.047" upper="1.047" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="THJ3" type="revolute">
    <parent link="thbase" />
    <child link="thproximal" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="0" upper="1.222" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="THJ2" type="revolute">
    <parent link="thproximal" />
    <child link="thhub" />
    <origin xyz="0 0 0.038" rpy="0 -0 0" />
    <axis xyz="1 0 0" />
    <limit lower="-0.209" upper="0.209" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="THJ1" type="revolute">
    <parent link="thhub" />
    <child link="thmiddle" />
    <origin xyz="0 0 0" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-0.524" upper="0.524" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
  <joint name="THJ0" type="revolute">
    <parent link="thmiddle" />
    <child link="thdistal" />
    <origin xyz="0 0 0.032" rpy="0 -0 0" />
    <axis xyz="0 1 0" />
    <limit lower="-1.571" upper="0" effort="10" velocity="5" />
    <dynamics damping="0.1" />
  </joint>
</robot>
