<?xml version="1.0"?>
<!-- written by planner.hands.demo.demo_hand_urdf: do not edit -->
<robot name="demo_hand">
  <link name="palm">
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.024 0.09 0.1"/></geometry></collision>
  </link>
  <joint name="ff_0" type="revolute">
    <parent link="palm"/><child link="ff_base"/>
    <origin xyz="0 -0.03 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="6"/>
  </joint>
  <link name="ff_base">
    <collision><origin xyz="0 0 0.008"/><geometry><capsule radius="0.01" length="0.016"/></geometry></collision>
  </link>
  <joint name="ff_1" type="revolute">
    <parent link="ff_base"/><child link="ff_proximal"/>
    <origin xyz="0 0 0.016" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.6" effort="0.7" velocity="6"/>
  </joint>
  <link name="ff_proximal">
    <collision><origin xyz="0 0 0.027"/><geometry><capsule radius="0.01" length="0.054"/></geometry></collision>
  </link>
  <joint name="ff_2" type="revolute">
    <parent link="ff_proximal"/><child link="ff_middle"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="ff_middle">
    <collision><origin xyz="0 0 0.02"/><geometry><capsule radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <joint name="ff_3" type="revolute">
    <parent link="ff_middle"/><child link="ff_distal"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="ff_distal">
    <collision><origin xyz="0 0 0.009"/><geometry><capsule radius="0.01" length="0.018"/></geometry></collision>
    <collision><origin xyz="0 0 0.03"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="mf_0" type="revolute">
    <parent link="palm"/><child link="mf_base"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="6"/>
  </joint>
  <link name="mf_base">
    <collision><origin xyz="0 0 0.008"/><geometry><capsule radius="0.01" length="0.016"/></geometry></collision>
  </link>
  <joint name="mf_1" type="revolute">
    <parent link="mf_base"/><child link="mf_proximal"/>
    <origin xyz="0 0 0.016" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.6" effort="0.7" velocity="6"/>
  </joint>
  <link name="mf_proximal">
    <collision><origin xyz="0 0 0.027"/><geometry><capsule radius="0.01" length="0.054"/></geometry></collision>
  </link>
  <joint name="mf_2" type="revolute">
    <parent link="mf_proximal"/><child link="mf_middle"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="mf_middle">
    <collision><origin xyz="0 0 0.02"/><geometry><capsule radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <joint name="mf_3" type="revolute">
    <parent link="mf_middle"/><child link="mf_distal"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="mf_distal">
    <collision><origin xyz="0 0 0.009"/><geometry><capsule radius="0.01" length="0.018"/></geometry></collision>
    <collision><origin xyz="0 0 0.03"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="rf_0" type="revolute">
    <parent link="palm"/><child link="rf_base"/>
    <origin xyz="0 0.03 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="6"/>
  </joint>
  <link name="rf_base">
    <collision><origin xyz="0 0 0.008"/><geometry><capsule radius="0.01" length="0.016"/></geometry></collision>
  </link>
  <joint name="rf_1" type="revolute">
    <parent link="rf_base"/><child link="rf_proximal"/>
    <origin xyz="0 0 0.016" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.6" effort="0.7" velocity="6"/>
  </joint>
  <link name="rf_proximal">
    <collision><origin xyz="0 0 0.027"/><geometry><capsule radius="0.01" length="0.054"/></geometry></collision>
  </link>
  <joint name="rf_2" type="revolute">
    <parent link="rf_proximal"/><child link="rf_middle"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="rf_middle">
    <collision><origin xyz="0 0 0.02"/><geometry><capsule radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <joint name="rf_3" type="revolute">
    <parent link="rf_middle"/><child link="rf_distal"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="rf_distal">
    <collision><origin xyz="0 0 0.009"/><geometry><capsule radius="0.01" length="0.018"/></geometry></collision>
    <collision><origin xyz="0 0 0.03"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
  <joint name="th_0" type="revolute">
    <parent link="palm"/><child link="th_base"/>
    <origin xyz="0.012 -0.035 0.03" rpy="0.785398163397448 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="1.8" effort="0.7" velocity="6"/>
  </joint>
  <link name="th_base">
    <collision><origin xyz="0 0 0.008"/><geometry><capsule radius="0.01" length="0.016"/></geometry></collision>
  </link>
  <joint name="th_1" type="revolute">
    <parent link="th_base"/><child link="th_proximal"/>
    <origin xyz="0 0 0.016" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="1.6" effort="0.7" velocity="6"/>
  </joint>
  <link name="th_proximal">
    <collision><origin xyz="0 0 0.025"/><geometry><capsule radius="0.01" length="0.05"/></geometry></collision>
  </link>
  <joint name="th_2" type="revolute">
    <parent link="th_proximal"/><child link="th_middle"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="th_middle">
    <collision><origin xyz="0 0 0.02"/><geometry><capsule radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <joint name="th_3" type="revolute">
    <parent link="th_middle"/><child link="th_distal"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="1.7" effort="0.7" velocity="6"/>
  </joint>
  <link name="th_distal">
    <collision><origin xyz="0 0 0.009"/><geometry><capsule radius="0.01" length="0.018"/></geometry></collision>
    <collision><origin xyz="0 0 0.03"/><geometry><sphere radius="0.012"/></geometry></collision>
  </link>
</robot>
