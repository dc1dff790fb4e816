# Shadow Dexterous Hand (right), from gymnasium-robotics' MJCF (envs/assets/hand), converted by
# dextog_dist.hand.mjcf_to_urdf. Link frames: the fingers flex about +x and the palm faces -y.
name: shadow
asset:
  kind: mjcf
  package: gymnasium_robotics
  path: envs/assets/hand/reach.xml
  root_body: "robot0:wrist"
  strip_prefix: "robot0:"
  visual_groups: [1]       # class robot0:D_Vizual (meshes)
  collision_groups: [4]    # class robot0:DC_Hand (capsules and boxes)
root_link: hand_root       # massless mount at the wrist joint, the floating wrist
fixed_joints: {WRJ1: 0.0, WRJ0: 0.0}
# Independent finger joints as in DexGraspNet (MuJoCo couples J0 to J1 by a tendon; we do not).
grasp_joints: [FFJ3, FFJ2, FFJ1, FFJ0,
               MFJ3, MFJ2, MFJ1, MFJ0,
               RFJ3, RFJ2, RFJ1, RFJ0,
               LFJ4, LFJ3, LFJ2, LFJ1, LFJ0,
               THJ4, THJ3, THJ2, THJ1, THJ0]
# Tip = pad centre on the distal capsule surface, normal = outward pad normal (link frame).
fingers:
  thumb:  {link: thdistal, tip: [-0.00918, 0.0, 0.017], normal: [-1.0, 0.0, 0.0]}
  index:  {link: ffdistal, tip: [0.0, -0.00705, 0.016], normal: [0.0, -1.0, 0.0]}
  middle: {link: mfdistal, tip: [0.0, -0.00705, 0.016], normal: [0.0, -1.0, 0.0]}
  ring:   {link: rfdistal, tip: [0.0, -0.00705, 0.016], normal: [0.0, -1.0, 0.0]}
  little: {link: lfdistal, tip: [0.0, -0.00705, 0.016], normal: [0.0, -1.0, 0.0]}
palm_link: palm
palm_centre: [0.011, -0.0111, 0.045]   # on the front face of the palm box C_palm0
palm_normal: [0.0, -1.0, 0.0]
contact_links:
  ffdistal:   {n: 6, normal: [0, -1, 0]}
  mfdistal:   {n: 6, normal: [0, -1, 0]}
  rfdistal:   {n: 6, normal: [0, -1, 0]}
  lfdistal:   {n: 6, normal: [0, -1, 0]}
  thdistal:   {n: 6, normal: [-1, 0, 0]}
  ffmiddle:   {n: 3, normal: [0, -1, 0]}
  mfmiddle:   {n: 3, normal: [0, -1, 0]}
  rfmiddle:   {n: 3, normal: [0, -1, 0]}
  lfmiddle:   {n: 3, normal: [0, -1, 0]}
  thmiddle:   {n: 3, normal: [-1, 0, 0]}
  ffproximal: {n: 3, normal: [0, -1, 0]}
  mfproximal: {n: 3, normal: [0, -1, 0]}
  rfproximal: {n: 3, normal: [0, -1, 0]}
  lfproximal: {n: 3, normal: [0, -1, 0]}
  palm:       {n: 8, normal: [0, -1, 0]}
mesh_collision: error      # the Shadow collision set is capsules and boxes only
named_poses:
  open: {}
  # A loose fist: fingers curled, thumb opposed across them (pads face the palm).
  fist: {FFJ2: 0.8, FFJ1: 0.8, FFJ0: 0.8, MFJ2: 0.8, MFJ1: 0.8, MFJ0: 0.8,
         RFJ2: 0.8, RFJ1: 0.8, RFJ0: 0.8, LFJ2: 0.8, LFJ1: 0.8, LFJ0: 0.8,
         THJ4: 0.7, THJ3: 0.07, THJ2: -0.15, THJ1: -0.46, THJ0: -1.55}
  # A pinch for thin objects: index and middle half flexed, ring and little curled away,
  # thumb opposed to the index and middle pads.
  pinch: {FFJ2: 0.6, FFJ1: 0.4, FFJ0: 0.2, MFJ2: 0.6, MFJ1: 0.4, MFJ0: 0.2,
          RFJ2: 1.4, RFJ1: 1.2, RFJ0: 0.8, LFJ2: 1.4, LFJ1: 1.2, LFJ0: 0.8,
          THJ4: 0.9, THJ3: 0.2, THJ2: -0.1, THJ1: -0.3, THJ0: -0.5}
