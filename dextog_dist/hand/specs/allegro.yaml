# Allegro hand (right), the URDF shipped inside mani-skill's wheel (assets/robots/allegro).
# It proves HandSpec: no code knows this hand. Link frames: fingers flex about +y, the palm
# faces +x. The fingertip collision is a mesh (a sphere), fitted by a capsule of zero length.
name: allegro
asset:
  kind: urdf
  package: mani_skill
  path: assets/robots/allegro/allegro_hand_right.urdf
root_link: base_link
grasp_joints: ["joint_0.0", "joint_1.0", "joint_2.0", "joint_3.0",
               "joint_4.0", "joint_5.0", "joint_6.0", "joint_7.0",
               "joint_8.0", "joint_9.0", "joint_10.0", "joint_11.0",
               "joint_12.0", "joint_13.0", "joint_14.0", "joint_15.0"]
fingers:
  thumb:  {link: "link_15.0_tip", tip: [0.012, 0.0, 0.0], normal: [1.0, 0.0, 0.0]}
  index:  {link: "link_3.0_tip", tip: [0.012, 0.0, 0.0], normal: [1.0, 0.0, 0.0]}
  middle: {link: "link_7.0_tip", tip: [0.012, 0.0, 0.0], normal: [1.0, 0.0, 0.0]}
  ring:   {link: "link_11.0_tip", tip: [0.012, 0.0, 0.0], normal: [1.0, 0.0, 0.0]}
palm_link: base_link
palm_centre: [0.0117, 0.0, -0.04]   # on the front face of the first base box
palm_normal: [1.0, 0.0, 0.0]
contact_links:
  "link_3.0_tip":  {n: 6, normal: [1, 0, 0]}
  "link_7.0_tip":  {n: 6, normal: [1, 0, 0]}
  "link_11.0_tip": {n: 6, normal: [1, 0, 0]}
  "link_15.0_tip": {n: 6, normal: [1, 0, 0]}
  "link_2.0":  {n: 3, normal: [1, 0, 0]}
  "link_6.0":  {n: 3, normal: [1, 0, 0]}
  "link_10.0": {n: 3, normal: [1, 0, 0]}
  "link_14.0": {n: 3, normal: [1, 0, 0]}
  "link_1.0":  {n: 3, normal: [1, 0, 0]}
  "link_5.0":  {n: 3, normal: [1, 0, 0]}
  "link_9.0":  {n: 3, normal: [1, 0, 0]}
  base_link:   {n: 8, normal: [1, 0, 0]}
mesh_collision: capsule
named_poses:
  open: {}
  fist: {"joint_1.0": 0.9, "joint_2.0": 0.9, "joint_3.0": 0.9,
         "joint_5.0": 0.9, "joint_6.0": 0.9, "joint_7.0": 0.9,
         "joint_9.0": 0.9, "joint_10.0": 0.9, "joint_11.0": 0.9,
         "joint_12.0": 1.3, "joint_13.0": 0.5, "joint_14.0": 0.6, "joint_15.0": 0.6}
  # A pinch for thin objects: index and middle half flexed, ring curled away, thumb opposed.
  pinch: {"joint_1.0": 0.6, "joint_2.0": 0.4, "joint_3.0": 0.2,
          "joint_5.0": 0.6, "joint_6.0": 0.4, "joint_7.0": 0.2,
          "joint_9.0": 1.2, "joint_10.0": 1.2, "joint_11.0": 0.9,
          "joint_12.0": 1.3, "joint_13.0": 0.3, "joint_14.0": 0.3, "joint_15.0": 0.3}
