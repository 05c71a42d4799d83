# C2Dex map for the Shadow Dexterous Hand (right) of gymnasium-robotics (MuJoCo model,
# Apache-2.0 code; see gymnasium_robotics/envs/assets/LICENSE.md). The model is read from the
# installed package, nothing is copied. Its 24 hinge joints: WRJ1, WRJ0, then per finger J3..J0
# (J3 = abduction, J0 = distal), LFJ4 (metacarpal), THJ4..THJ0. The distal joints FFJ0, MFJ0,
# RFJ0, LFJ0 have no actuator: they follow J1 through the narrow coupling tendons T_*J1c
# (0.00705·J0 − 0.00805·J1 ∈ ±0.001), read as J0 = 1.1418·J1 (the band centre, clamped to
# J0's range). 20 actuated joints remain, in the model's actuator order.
name: shadow_right
side: right
mjcf: pkg://gymnasium_robotics/envs/assets/hand/reach.xml
root_body: "robot0:hand mount"
# Palm frame: z = fingers, +x = toward the thumb/index, −y = palmar. The base sits on the
# forearm at the wrist joint (fixed w.r.t. the forearm, so the wrist joints move the hand):
# x_base = −y_palm (out of the palm), y_base = x_palm (thumb side), z_base = z_palm.
base: {link: "robot0:forearm", xyz: [0.0, 0.0, 0.256], rpy: [0.0, 0.0, -1.5707963267948966]}
keypoints:
  wrist: {link: "robot0:forearm", offset: [0.0, 0.0, 0.256]}
  thumb1: {link: "robot0:thbase", offset: [0.0, 0.0, 0.0]}
  thumb2: {link: "robot0:thhub", offset: [0.0, 0.0, 0.0]}
  thumb3: {link: "robot0:thdistal", offset: [0.0, 0.0, 0.0]}
  thumb_tip: {site: "robot0:S_thtip"}
  index1: {link: "robot0:ffproximal", offset: [0.0, 0.0, 0.0]}
  index2: {link: "robot0:ffmiddle", offset: [0.0, 0.0, 0.0]}
  index3: {link: "robot0:ffdistal", offset: [0.0, 0.0, 0.0]}
  index_tip: {site: "robot0:S_fftip"}
  middle1: {link: "robot0:mfproximal", offset: [0.0, 0.0, 0.0]}
  middle2: {link: "robot0:mfmiddle", offset: [0.0, 0.0, 0.0]}
  middle3: {link: "robot0:mfdistal", offset: [0.0, 0.0, 0.0]}
  middle_tip: {site: "robot0:S_mftip"}
  ring1: {link: "robot0:rfproximal", offset: [0.0, 0.0, 0.0]}
  ring2: {link: "robot0:rfmiddle", offset: [0.0, 0.0, 0.0]}
  ring3: {link: "robot0:rfdistal", offset: [0.0, 0.0, 0.0]}
  ring_tip: {site: "robot0:S_rftip"}
  little1: {link: "robot0:lfproximal", offset: [0.0, 0.0, 0.0]}
  little2: {link: "robot0:lfmiddle", offset: [0.0, 0.0, 0.0]}
  little3: {link: "robot0:lfdistal", offset: [0.0, 0.0, 0.0]}
  little_tip: {site: "robot0:S_lftip"}
# Finger pads on the palmar (−y) side of the collision capsules; the thumb's pad faces −x of
# its distal link (the side THJ0's negative flexion leads with).
pads:
  thumb: {link: "robot0:thdistal", offset: [-0.00918, 0.0, 0.015], normal: [-1.0, 0.0, 0.0]}
  index: {link: "robot0:ffdistal", offset: [0.0, -0.00705, 0.014], normal: [0.0, -1.0, 0.0]}
  middle: {link: "robot0:mfdistal", offset: [0.0, -0.00705, 0.014], normal: [0.0, -1.0, 0.0]}
  ring: {link: "robot0:rfdistal", offset: [0.0, -0.00705, 0.014], normal: [0.0, -1.0, 0.0]}
  little: {link: "robot0:lfdistal", offset: [0.0, -0.00705, 0.014], normal: [0.0, -1.0, 0.0]}
  thumb_proximal: {link: "robot0:thmiddle", offset: [-0.011, 0.0, 0.016], normal: [-1.0, 0.0, 0.0]}
  index_proximal: {link: "robot0:ffproximal", offset: [0.0, -0.01, 0.0225], normal: [0.0, -1.0, 0.0]}
  middle_proximal: {link: "robot0:mfproximal", offset: [0.0, -0.01, 0.0225], normal: [0.0, -1.0, 0.0]}
  ring_proximal: {link: "robot0:rfproximal", offset: [0.0, -0.01, 0.0225], normal: [0.0, -1.0, 0.0]}
  little_proximal: {link: "robot0:lfproximal", offset: [0.0, -0.01, 0.0225], normal: [0.0, -1.0, 0.0]}
  palm: {link: "robot0:palm", offset: [0.011, -0.0111, 0.04], normal: [0.0, -1.0, 0.0]}
collision:
  # 1 mm visual placeholder boxes that the model leaves collidable, and the forearm (motor
  # housing, a convex mesh whose covering capsule would reach over the wrist): not part of
  # the hand's contact model. MuJoCo still simulates them.
  skip: ["robot0:V_thbase", "robot0:V_thhub", "robot0:C_forearm"]
