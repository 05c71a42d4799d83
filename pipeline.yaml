# The C2Dex pipeline. Tasks are plain functions in tasks/; datasets/ holds the adapters.
# `c2dex run` computes what is missing or stale; docs/engine.md describes every field.
paths: {tasks: tasks, datasets: datasets, cache: cache, results: results}

datasets:
  synth: {adapter: synthetic, root: data/synth}          # make one: c2dex synth --out data/synth
  synth_dev: {adapter: synthetic, root: data/dev}        # docs/tuning.md: the only set tuning may look at
  synth_test: {adapter: synthetic, root: data/test}      # docs/tuning.md: acceptance numbers only
  synth_holdout: {adapter: synthetic, root: data/holdout}  # docs/tuning.md: a fresh split (seed 303) for rules the test set suggested
  synth3_dev: {adapter: synthetic, root: data/dev3}      # docs/tuning.md: synthhoi-v3 dev set (seed 111)
  synth3_test: {adapter: synthetic, root: data/test3}    # docs/tuning.md: synthhoi-v3 test set (seed 222), acceptance only
  synth3_holdout: {adapter: synthetic, root: data/holdout3}   # docs/tuning.md: synthhoi-v3 holdout (seed 333), acceptance only
  synth3_accept: {adapter: synthetic, root: data/accept3}     # docs/tuning.md: synthhoi-v3 (seed 444), acceptance of 2026-12-22
  synth3_accept5: {adapter: synthetic, root: data/accept5}    # docs/tuning.md: synthhoi-v3 (seed 555), acceptance of the `oppose` variant; the planner's dev set since
  synth3_accept6: {adapter: synthetic, root: data/accept6}    # docs/tuning.md: synthhoi-v3 (seed 666), acceptance of `sim.refine: cem`
  synth3_accept7: {adapter: synthetic, root: data/accept7}    # docs/tuning.md: synthhoi-v3 (seed 777), acceptance of the refiner's budget
  synth3_accept8: {adapter: synthetic, root: data/accept8}    # docs/tuning.md: synthhoi-v3 (seed 888), the `palm` variant and the wrist's stiffness (oracle)
  synth3_accept9: {adapter: synthetic, root: data/accept9}    # docs/tuning.md: synthhoi-v3 (seed 999), the 3 ms timestep with the planner
  synth3_accept10: {adapter: synthetic, root: data/accept10}  # docs/tuning.md: synthhoi-v3 (seed 1010), the stiffer wrist weld with the planner
  synth3_accept11: {adapter: synthetic, root: data/accept11}  # docs/tuning.md: synthhoi-v3 (seed 1111, 30 seqs), the full-profile `make tables` (issue 21)
  synth4_dev: {adapter: synthetic, root: data/dev4}            # docs/tuning.md: synthhoi-v4 dev set (seed 4111)
  synth4_accept: {adapter: synthetic, root: data/accept4_1}   # docs/tuning.md: synthhoi-v4 (seed 4222), issue 20's acceptance on v4
  synth3_accept12: {adapter: synthetic, root: data/accept12}  # docs/tuning.md: synthhoi-v3 (seed 1212, 20 seqs), generated before the depth anchor was chosen on dev, run after
  synth3_accept13: {adapter: synthetic, root: data/accept13}  # docs/tuning.md: synthhoi-v3 (seed 1313, 20 seqs), generated before the ray-only object fusion was judged on dev
  synth3_accept14: {adapter: synthetic, root: data/accept14}  # docs/tuning.md: synthhoi-v3 (seed 1414, 20 seqs), generated before any run on it; the smoothness term's fresh split (seen)
  synth3_accept15: {adapter: synthetic, root: data/accept15}  # docs/tuning.md: synthhoi-v3 (seed 1515, 20 seqs), generated before any run on it, for the segment test along the camera ray (issue 23)
  synth4_accept2: {adapter: synthetic, root: data/accept4_2}  # docs/tuning.md: synthhoi-v4 (seed 4333), generated after the approach clearance was fixed on dev
  dexycb:                          # NVlabs DexYCB; needs MANO and your upstream runs for perception
    adapter: dexycb
    root: data/dexycb
    mano_dir: data/mano            # MANO_RIGHT.pkl + MANO_LEFT.pkl
    # camera: "836212060125"       # default: the first serial of each meta.yml
    # list: data/dexycb_subset.txt # "subject/seq" lines (the paper's 45-sequence list is not public)
    # upstream_root: data/dexycb_upstream   # <subject__seq>/{dynhamr, sam3d, ob_in_cam | poses.json}
    # fps: 25                      # uncertain (formats.md §4)
  taco:                            # TACO; needs MANO and your upstream runs for perception
    adapter: taco
    root: data/taco
    mano_dir: data/mano
    # camera: "22070938"
    # upstream_root: data/taco_upstream
  video:                           # your own: <seq>/{video.mp4, dynhamr/, sam3d/, ob_in_cam/ | poses.json}
    adapter: video
    root: data/videos
  hoi:                             # your own captures: <seq>/{meta.json, hand.npz, object.npz, object.obj}
    adapter: hoi                   # docs/own-data.md; `c2dex convert` writes them from GRAB, ARCTIC, TACO
    root: data/hoi                 # --set datasets.hoi.root=PATH for another folder
    # mano_dir: data/mano          # use MANO parameters as given (else the anny hand is fitted)
    # virtual_camera: follow       # no meta.json camera: follow the object (default fixed; docs/own-data.md)

params:
  frames:
    image_format: jpg
    jpeg_quality: 92
    resample: false        # a video/perception frame-count mismatch is an error unless true

  hand:
    mano_dir: data/mano    # MANO_RIGHT.pkl + MANO_LEFT.pkl, for tracks whose backend is MANO (DexYCB, TACO, own video)

  contacts:
    hit: nearest           # first | nearest: which of a ray's object hits is the contact (observe.py)
    gamma_n: 0.5           # normal consistency w = −n_h·n_o/(|n_h||n_o|) must exceed this
    max_distance: 0.05     # m: a ray hit farther than this from its hand vertex is no contact
    depth_window: null     # m, our option: the gap measured from the frame's depth offset (hits within this window; null: off)
    depth_quantile: 0.5    # the offset's quantile of the frame's gaps (observe.py depth_offsets)
    stabilize: true        # false: frame-wise targets (the paper's "w/o CC" ablation)
    fill_unstable: false   # true: frames no stable contact covers keep their observed targets (our option)
    dbscan_eps: 0.02       # m: DBSCAN neighbourhood in the canonical object frame
    min_samples: 5         # DBSCAN core-point size
    min_support: 0.0       # our option: a stable contact's cluster holds at least this share of its segment's frames (0: off)
  objects:
    convex: {threshold: 0.05, max_convex_hull: 16, seed: 0}   # CoACD, for MuJoCo collisions
  segments:
    eps_theta: 0.2         # rad: ‖θ_{t+1} − θ_t‖ over the 45 finger angles
    eps_trans: 0.004       # m: frame-to-frame change of the wrist position in the object frame
    eps_rot: 0.06          # rad: frame-to-frame change of the hand orientation in the object frame
    smooth: 3.0            # frames: Gaussian σ before the test (0 = the paper's literal test)
    eps_depth: 0.012       # m: the wrist's step split along the camera ray: across it < eps_trans, along it < this (null: the paper's isotropic test; contacts/segments.py; docs/tuning.md)
  eval:
    sd_frames: 8           # held frames simulated per trajectory for simulation displacement
    cd_frames: 10          # frames of the object Chamfer distance / F@5
  sim:
    sd: {steps: 1000, duration: 0.1458333, friction: 3.0, torsional: 0.01, rolling: 0.0001,
         density: 500.0, iterations: 100, overlap: 0.3}   # c2dex_flow/sim/displacement.py
    # --- execution in physics (issue 10; tasks/sim.py, docs/sim.md) ---
    scene: {timestep: 0.002, iterations: 50, impratio: 10.0, density: 500.0, mass_source: ycb, friction: 3.0,
            torsional: 0.01, rolling: 0.0001, table: true, table_friction: 0.5, kp: 10.0,
            damping: 0.1, max_speed: 50.0,
            collision: proxies,     # hand geoms = the retargeting's proxy spheres; c2dex_flow/sim/scene.py
            wrist_path: track,      # the wrist target moves between frames, led by the weld's lag (sim/batch.py)
            weld_timeconst: 0.01}   # s: the wrist weld's stiffness (docs/sim.md)
    register: true         # carry the trajectory onto the true initial object pose (sim/alignment.py)
    grip: {enabled: true, mode: force, depth: 0.02, gate: 0.02, damping: 0.0001, margin: 100.0,
           finger_force: 10.0, thumb_force: 15.0, ramp_frames: 5,
           approach_frames: 0, clearance: 0.01}   # servo targets that grip (sim/grip.py; margin,
                                                    # ramp, approach: v3 dev, docs/tuning.md)
    select: true           # rl_refine keeps the open-loop run where it follows the reconstruction better
    human: {piece_mass: 0.05, weld_stiffness: 10000.0, weld_damping: 100.0, press: 0.005,
           gate: 0.005}     # human_exec's welded hand pieces (sim/human.py; a diagnosis, docs/sim.md)
    backend: mujoco        # the refiner's batched copies (PPO's envs, CEM's samples): mujoco (CPU, mujoco.rollout)
                           # | warp (MuJoCo Warp, CUDA where present; pip install '.[warp]'; sim/warp_stepper.py)
    refine: cem            # rl_refine's refiner: cem (receding-horizon CEM, sim/plan.py; dev: docs/tuning.md) | ppo
    cem: {samples: 32, horizon: 20, commit: 4, iterations: 4, elites: 6, std: 0.3, min_std: 0.05,
          knots: 3, w_pos: 100.0, w_rot: 3.0, w_action: 2.0, w_grip: 0.0, w_smooth: 10.0,
          diverged_cost: 1000.0, threads: 2,
          feedback: true, seed: 0,
          budget: 300000, early_stop: true,         # c2dex_flow/sim/plan.py PlannerConfig; budget: copy-frames
          commit_best: false}                       # per sequence, passes until the execution tracks; commit_best:
                                                    # each plan commits its best sample, not the elites' mean
    env: {num_envs: 16, threads: 2, pos_scale: 0.02, rot_scale: 0.2, finger_scale: 0.15,
          rsi_fraction: 0.9, term_pos: 0.06, term_rot: 1.0, min_steps: 8, max_episode_length: 400,
          seed: 0}                                     # c2dex_flow/sim/rl_env.py EnvConfig
    ppo: {iterations: 40, steps_per_env: 24, learning_rate: 0.0003, epochs: 4, mini_batches: 4,
          entropy_coef: 0.0, gamma: 0.99, lam: 0.95, desired_kl: 0.01, hidden: [128, 128],
          init_std: 0.37, head_gain: 0.01, seed: 0,     # 2-core CPU budget (docs/sim.md)
          check_every: 10,                            # early stopping: the policy's execution tracks
          curriculum: 0, curriculum_gravity: 0.0, curriculum_friction: 3.0,
          curriculum_term: 2.9}                       # training assist, off (sim/curriculum.py)
  hoi:
    refine: true           # false: the imported HOI, unrefined (the keypoint pipelines of Table I)
    iterations: 1000
    lr: 0.005
    w_contact: 30.0        # 8 until 2026-12-24 (variant paper_solve); with the depth anchor below, chosen on v3 dev
    w_sdf: 0.01
    w_reg: 10.0
    near_band: 0.003       # m: only vertices closer than this to the object get the SDF (only φ < 0 has a gradient)
    refresh_every: 10     # iterations between re-selections of those vertices
    log_every: 10
    reg_pose: 300.0        # L_reg sub-weights: anchors to the initial estimate … (docs/tuning.md; 15 until 2026-12-24)
    reg_rot: 10.0
    reg_transl: 1.0
    reg_transl_depth: 0.01 # × the translation anchor's along-ray part (1: isotropic, the paper; hoi/solve.py)
    reg_transl_accel: 10.0 # … and temporal smoothness of global motion and articulation
    reg_rot_accel: 10.0
    reg_pose_velocity: 50.0
    contact_scale: 0.0     # cm: > 0 makes L_contact robust (Geman–McClure; our option, hoi/solve.py; 2 until 2026-12-24)
    refine_object: false   # true: the object's pose shares the correction (our option, issue 23; hoi/solve.py)
    object_freedom: pose   # pose: its rotation and translation; depth: its translation along the camera ray only
    reg_object_rot: 10.0   # its L_reg sub-weights: anchors to the imported poses …
    reg_object_transl: 1.0
    reg_object_transl_depth: 1.0  # × its along-ray part (as reg_transl_depth)
    reg_object_transl_accel: 10.0  # … and smoothness of the corrected trajectory
    reg_object_rot_accel: 10.0

  # --- retargeting (issue 9; tasks/retarget.py) -------------------------------------------
  retarget:
    hand: inspire          # built-in name (inspire, shadow, inspire_left, …) or a path to a map/URDF/MJCF
    method: c2dex          # c2dex | anyteleop | dexpilot | geort (the variants below)
    init: {solver: lm, iterations: 4, coarse_iterations: 8, stride: 4, tip_weight: 4.0}   # batched LM
    solve:                 # the paper's objective and weights (c2dex_flow.retarget.SolveConfig)
      iterations: 3000
      lr: 0.02
      lambda_contact: 20000.0
      lambda_lap: 500.0
      lambda_pene: 100000.0
      lambda_smooth: 1.0
      n_object_points: 100
      use_lap: true        # false: "w/o Lap"
      use_contact: true    # false: "w/o CPL"
      lambda_palm: 0.0     # for execution (issue 20; off in the paper): the palm pad on the human palm's
      palm_surface: false  # stable contacts; and, in those frames, the active fingers onto the surface
      approach_clearance: 0.01  # for execution (issue 20; 0 in the paper): the hand keeps this far (m)
      approach_frames: 5        # off the object before and after its grasps, over so many frames (v3+v4 dev)
    # for execution (issue 20; c2dex_flow/retarget/opposition.py): the thumb's target moved where it
    # opposes the other active pads, when the human's targets score an opposition above `above`
    oppose: {enabled: false, above: 1.2, weight: 0.5, lead: 10, clearance: 0.01}
    dex: {scaling: null, low_pass_alpha: null}     # dex-retargeting (vector = AnyTeleop, DexPilot)
    geort: {fk_steps: 2000, ik_steps: 1500, human_samples: 20000, sides: [right, left]}   # GeoRT-style, once per hand (geort_model)

  # --- the robot as deployed (issue 25; tasks/arm.py, docs/arm.md) -----------------------------
  arm:
    robot: g1              # the Unitree G1 (29 DoF) with the Inspire on the trajectory's side
    waist: locked          # locked | free (waist yaw/roll/pitch join the IK)
    velocity_scale: 1.0    # fraction of the URDF's rated joint velocities the IK allows
    ik: {pos_tol: 0.01, rot_tol_deg: 5.0}   # a frame is reached within these (robot/arm/ik.py)
    # joint position control in arm_replay (sim/arm_scene.py): unitreerobotics/xr_teleoperate
    # robot_arm.py G1_29_ArmController gains (sourced); feed-forward: gravity (as xr_teleoperate),
    # velocity and inertia (ours: docs/arm.md "Simulation")
    sim: {kp_arm: 80.0, kd_arm: 3.0, kp_wrist: 40.0, kd_wrist: 1.5, kp_waist: 300.0, kd_waist: 3.0,
          velocity_feedforward: true, gravity_feedforward: true, inertia_feedforward: true}

  # --- sequence reports (issue 11; tasks/report.py, docs/report.md) ---------------------------
  report:
    contact_radius: 0.01   # m: an object vertex this close to a frame's contact target is in contact (heat map)
    images: true           # log the input frames in the rerun recording

variants:
  full: {}
  wo_cc: {contacts.stabilize: false}
  # --- retargeting (issue 9) ---
  wo_lap: {retarget.solve.use_lap: false}
  wo_cpl: {retarget.solve.use_contact: false}
  anyteleop: {retarget.method: anyteleop}
  dexpilot: {retarget.method: dexpilot}
  geort: {retarget.method: geort}
  # --- Table I's keypoint pipelines: dex-retargeting on the imported (unrefined) HOI, same RL ---
  kp_vector: {hoi.refine: false, retarget.method: anyteleop}
  kp_dexpilot: {hoi.refine: false, retarget.method: dexpilot}
  # --- issue 20's execution candidate, chosen on v3 dev (docs/sim.md "Opposing targets"): the
  # thumb's targets moved to oppose the other pads, and the hand opens 2 cm off the surface for
  # 8 frames before each grasp onset ---
  oppose: {retarget.oppose.enabled: true, sim.grip.approach_frames: 8, sim.grip.clearance: 0.02}
  # issue 20, not adopted (docs/sim.md "The palm on the object"): the robot's palm pad on the human
  # palm's stable contacts, the active fingers of those frames onto the surface
  palm: {retarget.solve.lambda_palm: 200000.0, retarget.solve.palm_surface: true}
  # --- issue 23: the object's pose shares the HOI solve's correction (hoi/solve.py) ---
  refine_obj: {hoi.refine_object: true}
  # issue 23: the paper's isotropic segment test (the default until 2026-12-25, when v3 dev chose
  # the split along the camera ray, segments.eps_depth 0.012; docs/tuning.md)
  paper_segments: {segments.eps_depth: null}
  # issue 23: the along-ray gate measured from the frame's closest approach (the 5 % quantile of its
  # normal-consistent hits' gaps within 6 cm), 2 cm wide, instead of 5 cm from each vertex (observe.py)
  anchored_gate: {contacts.depth_window: 0.06, contacts.depth_quantile: 0.05, contacts.max_distance: 0.02}
  # issue 23 (docs/tuning.md "The depth anchor"): the object's pose shares the correction with
  # its along-ray anchor as weak as the hand's, so that the two meet in depth (not adopted: CD worse)
  fuse_depth: {hoi.refine_object: true, hoi.reg_object_transl_depth: 0.01}
  # issue 23: the object moves along its camera ray only (no rotation, no lateral step), its
  # along-ray anchor as weak as the hand's: the two estimates' depths weighed alike
  fuse_ray: {hoi.refine_object: true, hoi.object_freedom: depth, hoi.reg_object_transl_depth: 0.01}
  # the planner rewarded for fingertip force where the reference holds (sim/plan.py w_grip; docs/tuning.md)
  cem_grip: {sim.cem.w_grip: 5.0}
  # the planner without the charge for the residual's change between frames (sim/plan.py w_smooth;
  # the default until 2026-12-25, when dev and accept14 chose w_smooth 10, then the variant cem_smooth; docs/tuning.md)
  cem_plain: {sim.cem.w_smooth: 0.0}
  # each plan commits the best sample it costed, not the elites' mean (sim/plan.py commit_best)
  cem_best: {sim.cem.commit_best: true}
  # the HOI solve's weights before the depth anchor (until 2026-12-24): isotropic anchor, robust pull
  paper_solve: {hoi.reg_transl_depth: 1.0, hoi.w_contact: 8.0, hoi.reg_pose: 15.0, hoi.contact_scale: 2.0}

defaults: {dataset: synth, variants: [full], targets: [import, hoi-metrics, figures]}

tasks:
  frames:
    fn: tasks/frames.py:extract_frames
    inputs: [source]
    params: [frames]
  perception:
    fn: tasks/perception.py:import_perception
    inputs: [source]
  ground_truth:
    fn: tasks/perception.py:import_ground_truth
    inputs: [source]

  object_convex:
    fn: tasks/objects.py:convex_parts
    inputs: [perception]
    params: [objects.convex]
  gt_convex:
    fn: tasks/objects.py:gt_convex_parts
    inputs: [ground_truth]
    params: [objects.convex]
  contact_obs:
    fn: tasks/hoi.py:contact_obs
    inputs: [perception]
    params: [hand.mano_dir, contacts.hit, contacts.gamma_n, contacts.max_distance, contacts.depth_window,
             contacts.depth_quantile]
  segments:
    fn: tasks/hoi.py:segments
    inputs: [perception]
    params: [hand.mano_dir, segments]
  stable_contacts:
    fn: tasks/hoi.py:stable
    inputs: [perception, contact_obs, segments]
    params: [contacts.stabilize, contacts.fill_unstable, contacts.dbscan_eps, contacts.min_samples,
             contacts.min_support]
  hoi_solve:
    fn: tasks/hoi.py:hoi_solve
    inputs: [perception, stable_contacts]
    params: [hand.mano_dir, hoi]
  truth:                   # the true object's SDF grid + the true hand pass, once per sequence
    fn: tasks/hoi.py:build_truth
    inputs: [ground_truth]
    params: [hand.mano_dir]
  init_eval:
    fn: tasks/hoi.py:init_eval
    inputs: [perception, truth, ground_truth, gt_convex]
    params: [hand.mano_dir, eval, sim.sd]
  hoi_eval:
    fn: tasks/hoi.py:hoi_eval
    inputs: [source, hoi_solve, truth, ground_truth, gt_convex, stable_contacts, contact_obs]
    params: [hand.mano_dir, eval, sim.sd]
  hoi_figure:
    fn: tasks/figures.py:hoi_figure
    inputs: [perception, hoi_solve, stable_contacts]
    params: [hand.mano_dir]
    export: {hoi.png: "results/{dataset}/figures/{seq}_{variant}_hoi.png"}
  contact_cause_eval:      # issue 23: where wrong contact observations come from (docs/metrics.md)
    fn: tasks/hoi.py:contact_cause_eval
    inputs: [perception, ground_truth, truth]
    params: [hand.mano_dir, contacts.hit, contacts.gamma_n, contacts.max_distance, contacts.depth_window,
             contacts.depth_quantile, contacts.dbscan_eps, contacts.min_samples, contacts.min_support, segments]
  contact_causes:
    fn: tasks/hoi.py:contact_causes_table
    scope: report
    inputs: [contact_cause_eval]
    export: {contact_causes.csv: "results/{dataset}/contact_causes.csv",
             contact_causes.md: "results/{dataset}/contact_causes.md"}
  hoi_metrics:
    fn: tasks/hoi.py:hoi_metrics
    scope: report
    inputs: [init_eval, hoi_eval]
    export: {hoi_metrics.csv: "results/{dataset}/hoi_metrics.csv"}

  # --- retargeting (issue 9) ---
  retarget_init:
    fn: tasks/retarget.py:retarget_init_task
    inputs: [hoi_solve]
    params: [hand.mano_dir, retarget.hand, retarget.init]
  geort_model:             # global: trained once per robot hand, shared by every sequence and dataset
    fn: tasks/retarget.py:geort_model
    scope: global
    params: [retarget.hand, retarget.method, retarget.geort]
  retarget_solve:
    fn: tasks/retarget.py:retarget_solve_task
    inputs: [hoi_solve, stable_contacts, retarget_init, geort_model]
    optional: [geort_model]  # unavailable unless retarget.method = geort
    params: [hand.mano_dir, retarget.hand, retarget.method, retarget.solve, retarget.oppose, retarget.dex]
    params_when:           # the C2Dex solve's settings: the baselines never read them, so their keys omit them
      retarget.solve: {retarget.method: c2dex}
      retarget.oppose: {retarget.method: c2dex}
  retarget_eval:
    fn: tasks/retarget.py:retarget_eval
    inputs: [source, retarget_solve, truth, ground_truth]
    params: [hand.mano_dir]
  retarget_table:
    fn: tasks/retarget.py:retarget_table
    scope: report
    inputs: [retarget_eval]
    params: [retarget.hand, retarget.solve.iterations]
    export: {table_retarget_solved.csv: "results/{dataset}/table_retarget_solved.csv",
             table_retarget_solved.md: "results/{dataset}/table_retarget_solved.md",
             table_retarget_solved.tex: "results/{dataset}/table_retarget_solved.tex"}

  # --- Table III (issue 9): the same retargeting from the ground-truth HOI track; its stable
  # contacts come from the same observation → segments → DBSCAN functions run on that track
  gt_contact_obs:
    fn: tasks/hoi.py:gt_contact_obs
    inputs: [ground_truth]
    params: [hand.mano_dir, contacts.hit, contacts.gamma_n, contacts.max_distance, contacts.depth_window,
             contacts.depth_quantile]
  gt_segments:
    fn: tasks/hoi.py:gt_segments
    inputs: [ground_truth]
    params: [hand.mano_dir, segments]
  gt_stable_contacts:
    fn: tasks/hoi.py:gt_stable
    inputs: [ground_truth, gt_contact_obs, gt_segments]
    params: [contacts.stabilize, contacts.fill_unstable, contacts.dbscan_eps, contacts.min_samples,
             contacts.min_support]
  gt_retarget_init:
    fn: tasks/retarget.py:gt_retarget_init
    inputs: [ground_truth]
    params: [hand.mano_dir, retarget.hand, retarget.init]
  gt_retarget_solve:
    fn: tasks/retarget.py:gt_retarget_solve
    inputs: [ground_truth, gt_stable_contacts, gt_retarget_init, geort_model]
    optional: [geort_model]
    params: [hand.mano_dir, retarget.hand, retarget.method, retarget.solve, retarget.oppose, retarget.dex]
    params_when: {retarget.solve: {retarget.method: c2dex}, retarget.oppose: {retarget.method: c2dex}}
  gt_retarget_eval:
    fn: tasks/retarget.py:gt_retarget_eval
    inputs: [source, gt_retarget_solve, truth, ground_truth]
    params: [hand.mano_dir]
  human_retarget_eval:     # Table III's `human` row: the true hand scored by the same functions
    fn: tasks/retarget.py:human_retarget_eval
    inputs: [source, truth, ground_truth]
    params: [hand.mano_dir]
  table_retarget:
    fn: tasks/retarget.py:table_retarget
    scope: report
    variants: [full, dexpilot, anyteleop, geort]
    inputs: [gt_retarget_eval, human_retarget_eval]
    params: [retarget.hand, retarget.solve.iterations]
    export: {table_retarget.csv: "results/{dataset}/table_retarget.csv",
             table_retarget.md: "results/{dataset}/table_retarget.md",
             table_retarget.tex: "results/{dataset}/table_retarget.tex"}

  # --- execution in physics (issue 10) ---
  replay:
    fn: tasks/sim.py:replay
    inputs: [source, retarget_solve, hoi_solve, ground_truth, gt_convex]
    params: [sim.scene, sim.register, sim.grip]
  rl_refine:
    fn: tasks/sim.py:rl_refine
    inputs: [source, retarget_solve, hoi_solve, ground_truth, gt_convex, object_convex]
    params: [sim.scene, sim.register, sim.grip, sim.select, sim.env, sim.ppo, sim.refine, sim.cem, sim.backend]
    export: {curve.png: "results/{dataset}/figures/{seq}_{variant}_rl_curve.png"}
  # calibration rows (issue 19): `static` (the object never moved) and `oracle` (the true HOI
  # through the C2Dex retargeting of Table III, then the same replay and refinement)
  static_exec:
    fn: tasks/sim.py:static_exec
    inputs: [source, ground_truth]
  human_exec:             # the human's own hand, kinematic, in the same physics (sim/human.py)
    fn: tasks/sim.py:human_exec
    inputs: [source, ground_truth, gt_convex]
    params: [sim.scene, sim.human, hand.mano_dir]
  oracle_replay:
    fn: tasks/sim.py:oracle_replay
    inputs: [source, gt_retarget_solve, ground_truth, gt_convex]
    params: [sim.scene, sim.grip]
  oracle_rl_refine:
    fn: tasks/sim.py:oracle_rl_refine
    inputs: [source, gt_retarget_solve, ground_truth, gt_convex]
    params: [sim.scene, sim.grip, sim.select, sim.env, sim.ppo, sim.refine, sim.cem, sim.backend]
  calibration:
    fn: tasks/sim.py:calibration
    scope: report
    variants: [full]       # one oracle per sequence, whatever variants the reading table spans
    inputs: [static_exec, oracle_replay, oracle_rl_refine]
  rl_eval:
    fn: tasks/sim.py:rl_eval
    scope: report
    inputs: [replay, rl_refine, calibration]
    export: {rl_success.csv: "results/{dataset}/rl_success.csv"}

  # --- the robot as deployed (issue 25; tasks/arm.py, docs/arm.md) ---
  arm_ik:
    fn: tasks/arm.py:arm_ik
    inputs: [retarget_solve, hoi_solve, ground_truth]
    params: [sim.register, arm.robot, arm.waist, arm.velocity_scale, arm.ik]
  arm_replay:
    fn: tasks/arm.py:arm_replay
    inputs: [source, retarget_solve, hoi_solve, ground_truth, gt_convex, arm_ik]
    params: [sim.scene, sim.register, sim.grip, arm.robot, arm.waist, arm.velocity_scale, arm.sim]
  arm_eval:
    fn: tasks/arm.py:arm_eval
    scope: report
    inputs: [arm_ik, arm_replay, replay]
    export: {arm_success.csv: "results/{dataset}/arm_success.csv"}

  # --- the paper's Tables I, II, IV (issue 11; tasks/tables.py); each spans its own variants ---
  table_e2e:
    fn: tasks/tables.py:table_e2e
    scope: report
    variants: [full, kp_vector, kp_dexpilot]
    inputs: [rl_refine, calibration]
    params: [hoi.iterations, retarget.solve.iterations, sim.ppo.iterations, sim.env.num_envs, sim.refine, sim.cem]
    export: {table_e2e.csv: "results/{dataset}/table_e2e.csv", table_e2e.md: "results/{dataset}/table_e2e.md",
             table_e2e.tex: "results/{dataset}/table_e2e.tex"}
  table_hoi:
    fn: tasks/tables.py:table_hoi
    scope: report
    variants: [full, wo_cc]
    inputs: [init_eval, hoi_eval]
    params: [hoi.iterations, retarget.solve.iterations, sim.ppo.iterations, sim.env.num_envs, sim.refine, sim.cem]
    export: {table_hoi.csv: "results/{dataset}/table_hoi.csv", table_hoi.md: "results/{dataset}/table_hoi.md",
             table_hoi.tex: "results/{dataset}/table_hoi.tex"}
  table_ablation:
    fn: tasks/tables.py:table_ablation
    scope: report
    variants: [wo_cc, wo_lap, wo_cpl, full]
    inputs: [rl_refine, calibration]
    params: [hoi.iterations, retarget.solve.iterations, sim.ppo.iterations, sim.env.num_envs, sim.refine, sim.cem]
    export: {table_ablation.csv: "results/{dataset}/table_ablation.csv",
             table_ablation.md: "results/{dataset}/table_ablation.md",
             table_ablation.tex: "results/{dataset}/table_ablation.tex"}
  # --- sequence reports (issue 11): `c2dex report --seq S`, `make report` (docs/report.md) ---
  report:
    fn: tasks/report.py:report
    inputs: [frames, hoi_solve, stable_contacts, retarget_solve, ground_truth, truth, replay, rl_refine,
             arm_ik, arm_replay]
    optional: [frames, ground_truth, truth, replay]  # own videos: no truth, so no simulation; captures: no video
    if_computed: [rl_refine, arm_ik, arm_replay]   # shown where computed (c2dex run rl / arm-eval), never run for a report
    params: [hand.mano_dir, report]
    export: {overlay.mp4: "results/{dataset}/report/{seq}_{variant}/overlay.mp4",
             overlay.webm: "results/{dataset}/report/{seq}_{variant}/overlay.webm",
             contacts.png: "results/{dataset}/report/{seq}_{variant}/contacts.png",
             errors.png: "results/{dataset}/report/{seq}_{variant}/errors.png",
             physics.png: "results/{dataset}/report/{seq}_{variant}/physics.png",
             arm_tracking.png: "results/{dataset}/report/{seq}_{variant}/arm_tracking.png",
             scene.rrd: "results/{dataset}/report/{seq}_{variant}/scene.rrd",
             summary.json: "results/{dataset}/report/{seq}_{variant}/summary.json"}

targets:
  import: [frames, perception, ground_truth]   # a target may not share a task's name
  retarget: [retarget_solve]
  retarget-metrics: {tasks: [retarget_table], variants: [full, dexpilot, anyteleop, geort]}
  table-retarget: {tasks: [table_retarget], variants: [full, dexpilot, anyteleop, geort]}   # Table III
  hoi: [hoi_solve]
  sim-assets: [object_convex, gt_convex]
  hoi-metrics: [hoi_metrics]
  contact-causes: [contact_causes]
  figures: [hoi_figure]
  sim-replay: [replay]
  rl: [rl_refine]
  rl-eval: [rl_eval]
  arm-ik: [arm_ik]
  arm-eval: [arm_eval]                # issue 25: results/<dataset>/arm_success.csv
  table-e2e: [table_e2e]              # Table I
  table-hoi: [table_hoi]              # Table II
  table-ablation: [table_ablation]    # Table IV
  tables: [table_e2e, table_hoi, table_retarget, table_ablation]
  reports: [report]        # every sequence's report; `c2dex report` adds index.html (docs/report.md)

# allowed values, checked at load for params, --set and every variant (docs/engine.md)
checks:
  frames: {image_format: {choices: [jpg, png]}, jpeg_quality: {min: 0, max: 100}}
  contacts: {hit: {choices: [first, nearest]}, max_distance: {above: 0}, dbscan_eps: {above: 0},
             min_samples: {min: 1}, min_support: {min: 0, max: 1}, depth_window: {above: 0, nullable: true},
             depth_quantile: {min: 0, max: 1}}
  eval: {sd_frames: {min: 1}, cd_frames: {min: 1}}
  segments: {eps_theta: {above: 0}, eps_trans: {above: 0}, eps_rot: {above: 0}, smooth: {min: 0},
             eps_depth: {above: 0, nullable: true}}
  hoi: {iterations: {min: 0}, lr: {above: 0}, near_band: {above: 0}, refresh_every: {min: 1}, log_every: {min: 1},
        contact_scale: {min: 0}, reg_transl_depth: {above: 0},
        reg_object_transl_depth: {above: 0}, object_freedom: {choices: [pose, depth]}}
  sim:
    scene: {collision: {choices: [proxies, description]}, wrist_path: {choices: [track, interpolate, hold]},
            mass_source: {choices: [ycb, density]}, weld_timeconst: {above: 0}}
    grip: {depth: {min: 0}, gate: {above: 0}, damping: {above: 0}, mode: {choices: [force, depth]},
           margin: {above: 0}, finger_force: {above: 0}, thumb_force: {above: 0},
           approach_frames: {min: 0}, clearance: {min: 0}}
    env: {num_envs: {min: 1}, threads: {min: 1}, min_steps: {min: 0}, max_episode_length: {min: 1}}
    ppo: {iterations: {min: 1}, steps_per_env: {min: 1}, mini_batches: {min: 1}, epochs: {min: 1},
          check_every: {min: 0}, curriculum: {min: 0}, curriculum_gravity: {min: 0}, curriculum_friction: {min: 0},
          curriculum_term: {min: 0}}
    refine: {choices: [ppo, cem]}
    backend: {choices: [mujoco, warp]}
    human: {piece_mass: {above: 0}, weld_stiffness: {above: 0}, weld_damping: {above: 0}, press: {min: 0}, gate: {min: 0}}
    cem: {samples: {min: 1}, horizon: {min: 1}, commit: {min: 1}, iterations: {min: 1}, elites: {min: 1},
          knots: {min: 1}, threads: {min: 1}, std: {above: 0}, min_std: {above: 0}, budget: {min: 1},
          w_grip: {min: 0}, w_smooth: {min: 0}}
  arm: {robot: {choices: [g1]}, waist: {choices: [locked, free]}, velocity_scale: {above: 0, max: 1},
        ik: {pos_tol: {above: 0}, rot_tol_deg: {above: 0}},
        sim: {kp_arm: {above: 0}, kd_arm: {above: 0}, kp_wrist: {above: 0}, kd_wrist: {above: 0},
              kp_waist: {above: 0}, kd_waist: {above: 0}}}
  report: {contact_radius: {above: 0}}
  retarget: {method: {choices: [c2dex, anyteleop, dexpilot, geort]}, solve: {lambda_palm: {min: 0}, approach_clearance: {min: 0},
                                                                 approach_frames: {min: 1}}}
