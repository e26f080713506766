# semnav configuration. Every parameter of the paper (../shared/SPEC.md) lives here, with its unit in
# the key name ([Hz] _hz, [s] _s, [m] _m, [m/s] _mps, [rad/s] _radps, [deg] _deg).
# Validate with `semnav config check config.yaml`; override with `--set key.path=value` or
# SEMNAV__KEY__PATH=value. Unknown keys are errors. Field docs: semnav/config/schema.py.
# This file holds every key of the schema with its default (tests/config/test_config.py walks the
# schema): `training`, `labels` and `sim` are read only by training, data generation, the simulator
# and the evaluation, never by `semnav run`.

logging:
  level: info
  format: auto

rates:
  tasks:
    observation_hz: 10.0
    generator_hz: 0.5
    segmentation_hz: 2.5
    reevaluation_hz: 2.5
    planner_hz: 50.0
    status_hz: 1.0
    outputs_hz: 2.0
  inputs:
    lidar:
      rate_hz: 10.0
      timeout_s: 1.0
    camera:
      rate_hz: 10.0
      timeout_s: 1.0
    odom:
      rate_hz: 50.0
      timeout_s: 0.2
    gps:
      rate_hz: 5.0
      timeout_s: 2.0

robot:
  height_m: 0.8
  footprint_m: 0.9
  max_speed_mps: 2.0
  min_speed_mps: -0.5
  max_yaw_rate_radps: 1.5
  max_accel_mps2: 1.0
  max_yaw_accel_radps2: 3.0

lidar:
  beams: 64
  vertical_fov_deg: 33.2
  vertical_center_deg: 0.0    # centre of the vertical FOV [deg]; HDL-64E: about -11.4
  columns: 1024
  min_range_m: 0.3
  max_range_m: 60.0
  dropout: 0.02
  range_noise_m: 0.01
  T_base_lidar:
  - [1.0, 0.0, 0.0, 0.1]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.85]
  - [0.0, 0.0, 0.0, 1.0]
  intake:                     # every decoded cloud is cleaned first (semnav/lidar_intake.py)
    drop_zeros: true          # exact (0, 0, 0) rows are no-return pixels (Ouster organised clouds)
    body_box_m: null          # base-frame [x0, x1, y0, y1, z0, z1] of the robot's body; null: footprint, height + margin
    body_margin_m: 0.1
    ground_ring_m: [1.0, 8.0] # ground-plane check: lowest returns between these ranges [m] ...
    ground_warn_m: 0.2        # ... should sit at z = 0; farther: a warning (check lidar.T_base_lidar)

camera:
  width_px: 640
  height_px: 480
  fx: 320.0
  fy: 320.0
  cx: 320.0
  cy: 240.0
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  T_rc:
  - [0.0, -1.0, 0.0, 0.0]
  - [-0.139173, 0.0, -0.990268, 0.939952]
  - [0.990268, 0.0, -0.139173, -0.221338]
  - [0.0, 0.0, 0.0, 1.0]

frames:                       # frame ids and stamps are checked at intake, not trusted (RELIABILITY #16)
  # Built in: the base (base_frame, base_aliases and semnav's own `base`: identity), `lidar`
  # (lidar.T_base_lidar) and `camera` (inverse of camera.T_rc, the optical frame). A cloud or an
  # image in a frame not listed here, or a goal in a frame with no transform to odom, is refused.
  base_frame: base_link
  base_aliases: [base_footprint]  # taken as the base itself: remove if yours is offset from it
  odom_frame: odom
  odom_aliases: []
  transforms:                 # base <- frame, via `parent` (default: the base); or a bare 4x4 matrix
    # Each: parent, then either matrix (4x4) or translation_m + rotation_quat_xyzw (parent <- frame).
    os_sensor:                     # the Ouster's housing frame is the mount of lidar.T_base_lidar
      {parent: lidar, matrix: null, translation_m: [0.0, 0.0, 0.0], rotation_quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
    os_lidar:                      # Ouster lidar_to_sensor: 180 deg about z, 36.18 mm up (OS1)
      parent: os_sensor
      matrix: null
      translation_m: [0.0, 0.0, 0.03618]
      rotation_quat_xyzw: [0.0, 0.0, 1.0, 0.0]
    velodyne:
      {parent: lidar, matrix: null, translation_m: [0.0, 0.0, 0.0], rotation_quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
    camera_color_optical_frame:    # RealSense naming of the camera.T_rc frame
      {parent: camera, matrix: null, translation_m: [0.0, 0.0, 0.0], rotation_quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
  odom_transforms: {}         # odom <- frame for goals in other frames, e.g. map: {translation_m: [...], ...}
  stamp_tolerance_s: 0.5      # [s] LiDAR/camera/odometry/GPS stamps older or newer are refused; null: off
  stamp_clock: auto           # auto | wall (epoch) | monotonic (the simulator's): what stamps are compared with
  max_odom_position_m: 1000000.0  # [m] odometry |x| or |y| beyond this is refused

elevation:
  length_m: 18.0
  width_m: 18.0
  x_min_m: -1.0
  resolution_m: 0.1
  canopy_factor: 1.5
  memory_s: 3.0
  fill_s: 2.0                 # unknown cells keep the heights earlier scans saw there this long [s]
  support:                    # a cell's height needs this many returns around it (a stray return is no obstacle)
    face_m: [0.05, 0.1]       # smallest obstacle face (width, height) [m]: its expected returns at range r ...
    fill: 0.5                 # ... times this share ...
    min_returns: 2            # ... and at least this many

collision:
  theta_max_deg: 25.0
  densify_step_m: 0.1         # arc-length sampling step along each path [m]
  slope_baseline_m: 0.9       # z_{i-1} read this far behind z_i (one robot length; ours, docs/ARCHITECTURE.md) [m]
  face_min_m: 0.1             # a cell whose returns span more than this holds a vertical face [m]
  blind_ring_level: true      # unknown cells in the LiDAR's blind ring are level ground (its lowest beam's reach)
  unknown:
    # free | blocked | blocked_beyond | blocked_near | holes (LiDAR-only drops, for the
    # collision filter and as the local planner's obstacle cells; docs/ARCHITECTURE.md "Holes",
    # the closed-loop figures in docs/EVAL.md). free lets the robot into every hole.
    mode: holes
    range_m: 12.0
    near_m: [3.0, 7.0]
    hole_memory_s: 20.0       # found holes stay this long through the blind ring, moved with odometry [s]

selection:
  gamma: 0.8
  alpha1: 4.0
  alpha2: 0.2
  goal_horizon_m: null        # J_goal to a point this far toward a farther goal; null: to the goal (paper)
  detour_budget_m: 15.0       # (ours) this much farther than the closest yet: J_goal pulls harder; null: paper
  detour_horizon_m: 20.0      # ... toward a point this far toward the goal, until closer than ever
  occlusion_cost: 2.0
  occlusion_threshold: 2.0
  out_of_image_cost: 2.0
  hysteresis: 0.5
  hysteresis_rel: 0.0         # (ours) margin also this share of the cheaper plan's semantic J(y'); 0: epsilon alone (paper)
  plan_finish_radius_m: 0.0   # (ours) finished with the last waypoint this near or all but it passed; 0: all passed
  policy: async
  terrain_placement: false    # (ours) waypoints on the elevation map's ground before projection; false: z = 0
  ground_memory_s: 0.0        # (ours) c_j of ground seen kept this long, for waypoints in front but off the image; 0: C_out
  ground_memory_cell_m: 0.5   # ... the memory's cell side [m]
  ground_memory_range_m: 15.0 # ... ground farther from the camera is not kept [m]
  route_lookahead_m: 15.0     # (ours) J_goal's and the progress scorer's point on a route: this far past the robot's place
  visited_cell_m: 2.0         # (ours) the visited scorer's cells [m] (kept only with a visited scorer)
  visited_memory_s: 600.0     # ... forgotten this long after the robot was last there [s]
  visited_min_age_s: 30.0     # ... a waypoint counts in a cell visited at least this long ago [s]
  # keep-out classes (not in the paper): ground-level classes never to enter. Their pixels are put
  # on the ground and remembered; a path segment or its sides near one: c_j += keep_out_cost
  keep_out_classes: [hole]
  keep_out_cost: 20.0
  keep_out_margin_m: 0.6      # side lines' offset from the path [m]
  keep_out_step_m: 0.25       # sample spacing along a segment [m]
  keep_out_cell_m: 0.1        # remembered cells' size [m]
  keep_out_memory_s: 10.0     # forgotten this long after last seen [s]
  keep_out_min_frames: 2      # a cell counts once seen in this many frames
  keep_out_range_m: 10.0      # keep-out pixels farther on the ground are ignored [m]
  # semantic (J(y')), goal (J_goal); ours, off: progress (metres toward the goal or a route's point,
  # e.g. weight 0.5), visited (ground driven over a while ago, e.g. weight 2), smoothness, length
  scorers:
  - name: semantic
    weight: 1.0
  - name: goal
    weight: 1.0

segmentation:                 # Sec. III-B.2: I_c = C[argmax_i S_i] (Eq. vlm_costmap)
  # oracle: simulator ground truth + noise (simulation only, named "oracle" in every output);
  # clipseg: the paper's model; flat: every pixel is the cheapest class (no perception).
  backend: oracle
  prompt_template: a photo of a {}   # exactly one {} for the class name
  classes:                    # name -> cost; changeable at run time (validated, swapped atomically)
  - name: pavement
    cost: 0.0
  - name: grass
    cost: 2.0
  - name: tree
    cost: 3.0
  - name: wall
    cost: 3.0
  - name: stairs
    cost: 3.0
  - name: person
    cost: 3.0
  - name: hole
    cost: 3.0
  - name: sky
    cost: 4.0
  clipseg:
    model: CIDAS/clipseg-rd64-refined  # hub id (read from the local cache only) or a local directory
    cache_dir: null           # hub cache; null: HF_HUB_CACHE / HF_HOME / ~/.cache/huggingface/hub
    allow_download: false     # true: fetch at start-up when not cached (never with HF_HUB_OFFLINE)
    input_size_px: 352        # square model input [px], a multiple of the patch size (16)
    output_size_px: 352       # side of the per-class maps S_i [px]; I_c is resized to the camera image
    backend: auto             # auto | torch | onnxruntime | openvino (the last two: extras [onnx], [openvino])
    precision: auto           # auto | fp32 | bf16 | fp16 | int8; on CUDA auto is fp16/bf16 (torch)
    # with backend or precision auto, every available CPU path is timed at start-up and the fastest
    # whose logits differ from torch fp32 by at most max_rel_logit_diff of their range is kept
    max_rel_logit_diff: 0.05
    select_calls: 2           # timed calls per path at start-up
    path_cache: true          # keep the ONNX export and the choice on disk; a later start reuses them
    path_cache_dir: null      # null: $XDG_CACHE_HOME/semnav/clipseg, else ~/.cache/semnav/clipseg
    device: auto              # auto: cuda when available
    threads: 2                # torch intra-op threads
    channels_last: true       # memory format of the convolutions
  oracle:                     # noise of the ground-truth segmenter (seeded)
    pixel_flip_prob: 0.01     # per pixel, read as a random other class
    blobs_per_frame: 0.5      # Poisson mean of misclassified elliptic blobs (a shadow read as an obstacle)
    blob_radius_px: 25.0      # typical blob semi-axis [px]
    blob_classes: []          # classes a blob is read as; []: any
    confusion_prob: 0.02      # per class and frame: its whole region read as another class
    seed: 0
    map_stride_px: 4          # probs are (C, H / stride, W / stride)
    aliases: {}               # sim class -> prompt class, overriding the sim table's mapping
    unmapped_class: null      # for sim classes with no prompt class; null: the costliest class

model:
  n_clouds: 3
  n_points: 2560
  voxel_m: 0.15
  history_states: 10
  history_dt_s: 0.5
  n_waypoints: 12
  waypoint_dt_s: 1.0
  feature_dim: 256
  latent_dim: 512
  decoder_hidden: 256        # GRU hidden size of the NaVAE decoder
  heatmap_resolution_m: 0.2  # I_seg cell [m]
  heatmap_size_m: 18.0       # I_seg side [m]
  heatmap_x_min_m: -1.0      # I_seg rear edge [m]: forward-facing like the elevation map
  heatmap_sigma_px: 5.0      # G_sigma [px]
  velocity_std_max_mps: 0.5  # bound on the decoder's per-step velocity std [m/s]

generator:
  kind: navae
  checkpoint: semnav/assets/navae/campus
  samples: 200
  max_accel_mps2: 0.5       # inference filter [m/s^2] (Sec. III-A.3)
  accel_mode: speed         # speed: change of |v| between waypoints; vector: |dv| incl. turning
  seg_filter: true          # drop candidates with a waypoint in non-traversable I_seg
  seg_threshold: 0.8        # I_seg below this is non-traversable (I_seg: 0 obstacle, 1 unseen, 2 free)
  velocity_noise: 0.0       # per-step velocity sampling noise; 0 = mean velocities given z (diversity from z)
  device: auto
  threads: 2

training:
  lr: 0.001
  weight_decay: 0.0001
  lr_decay: 0.9
  lr_decay_every_epochs: 10
  epochs: 40                    # NaVAE epochs of the shipped recipe (docs/MODEL_CARD.md)
  batch_size: 32
  seed: 0
  loss: lme
  collision_loss: true
  collision_weight: 10.0
  beta:                         # KL weight: start for warmup_epochs, then a linear ramp to end
    start: 0.1
    end: 1.0
    warmup_epochs: 0
    ramp_epochs: 4
  prior_samples: 6              # S prior samples z_p per context in each step
  coverage_weight: 1.0          # prior coverage term (0 = the paper's objective; MODEL_CARD)
  collision_sigma_px: 2.0       # GK smoothing of the semantic map for L_col [px]
  collision_soft_weight: 0.25   # M_sem of soft cells (grass, dirt); strict cells = 1
  val_fraction: 0.1             # fraction of worlds held out for validation
  pointnet_epochs: 6
  pointnet_batch_size: 16
  pointnet_class_weights: [1.0, 3.0]  # traversable, not
  # Fine-tuning from a checkpoint (semnav train ... --init CKPT): its own, shorter schedule.
  finetune_lr: 1.0e-4
  finetune_epochs: 8            # NaVAE; PointNet takes half as many (at least 1)
  finetune_beta_start: 1.0      # the KL weight is already at its end: no warm-up

labels:                       # automatic ground-truth futures (semnav.data.labels; training data only)
  r_max_m: 15.0                 # R_max: Dijkstra to the reachable frontier within it [m]
  diversity_m: 0.5              # a path is kept only if its end is this far from the others' [m]
  max_paths: 8                  # M_max: ground-truth futures per sample
  sample_dt_s: 0.5              # one sample every this along a driven route [s]
  speed_mps: 1.2                # cruise speed of routes and futures
  speed_jitter_mps: 0.3         # per-route cruise speed drawn in +- this
  max_accel_mps2: 0.5           # longitudinal limit of futures (the inference filter's)
  max_lateral_accel_mps2: 0.5   # v^2 kappa limit in turns
  frontier_bearing_max_deg: 120.0  # frontiers farther behind than this are dropped
  plan_resolution_m: 0.2        # Dijkstra grid of the futures
  route_resolution_m: 0.5       # Dijkstra grid of the driven routes
  inflation_m: 0.5              # strict cells grown by this before planning
  cost_weight: 1.0              # edge cost = length * (1 + cost_weight * class cost)
  route_length_m: [60.0, 240.0] # straight-line start-goal distance range
  cloud_dt_s: 0.1               # spacing of the clouds of one sample (the LiDAR period)
  cloud_max_range_m: 20.0       # points farther are dropped before voxelising
  semmap_resolution_m: 0.2      # local semantic map M_sem for the collision loss
  semmap_size_m: 18.0
  semmap_x_min_m: -1.0          # rear edge in the base frame (forward-facing like the elevation map)
  samples_per_shard: 256
  compress: true                # np.savez_compressed shards
  # Labels from recorded drives (semnav datagen --from-recording):
  recorded_step_m: 0.3          # a cell whose returns span more is an obstacle [m]
  recorded_unseen_cost: 2.0     # class cost of a cell the LiDAR saw but no camera view (as C_out)
  recorded_goal_ahead_m: 50.0   # a sample's goal: this far along the driven path [m]
  recorded_map_window_s: 30.0   # a local map holds the scans and views stamped within this [s] (odometry drifts)
  recorded_map_segment_s: 10.0  # samples this close in time share one local map [s]

planner:
  kind: dwa
  lookahead_m: 1.5
  cruise_speed_mps: 1.2
  clearance_m: 0.4
  dwa:
    v_samples: 11
    w_samples: 21
    horizon_s: 1.5
    heading_weight: 1.0
    progress_weight: 1.0
    clearance_weight: 0.5
    speed_weight: 0.3

safety:
  decel_mps2: 0.5             # comfort stop ramp: goal reached, no plan yet
  fault_decel_mps2: 2.0       # fault stop ramp: stale odom/lidar, lost plan, non-finite command, SIGTERM
  yaw_decel_radps2: 2.0
  plan_timeout_s: 4.0
  stop_distance_m: 0.5
  degraded_max_speed_mps: 0.5 # stale camera: geometric scorers only, speed capped at this

recovery:
  angle_deg: 90.0
  yaw_rate_radps: 0.6
  stuck_s: 15.0               # also turn when a followed plan moved the robot < stuck_distance_m in this long
  stuck_distance_m: 0.3
  stuck_drops_plan: false     # (ours) a stuck turn drops the plan; false: the plan is followed again after it

goal:
  tolerance_m: 1.5
  gps_heading: true             # turn a GPS goal's offset by the odometry frame's heading vs ENU
  gps_heading_window_m: 30.0    # estimated from the fixes over this much travel
  gps_heading_min_travel_m: 10.0 # taken as aligned (estimate 0) until this much travel

zenoh:
  session_config: deploy/zenoh/peer.json5   # JSON5 session config (peer mode), relative to this file
  listen: null              # endpoints to listen on, e.g. ["tcp/127.0.0.1:7448"]; null: as in the file
  connect: null             # endpoints to connect to, e.g. ["tcp/127.0.0.1:7447"]; null: as in the file
  multicast_scouting: null  # true/false; null: as in the file (off there)
  keys:                     # zenoh-bridge-ros2dds convention: ROS 2 topic without the leading slash
    namespace: ''           # optional prefix of every key, e.g. panther -> panther/cmd_vel
    lidar: ouster/points                         # sensor_msgs/PointCloud2
    camera: camera/image_raw                     # sensor_msgs/Image
    camera_compressed: camera/image_raw/compressed   # sensor_msgs/CompressedImage
    camera_info: camera/camera_info              # sensor_msgs/CameraInfo (optional)
    odom: odometry/filtered                      # nav_msgs/Odometry
    goal: goal_pose                              # geometry_msgs/PoseStamped
    gps: gps/fix                                 # sensor_msgs/NavSatFix (optional)
    gps_goal: gps_goal                           # sensor_msgs/NavSatFix used as a goal (optional)
    ground_truth_classes: sim/classes            # sensor_msgs/Image mono8 class ids (simulator only)
    sim_status: sim/status                       # queryable of `semnav mock`: JSON ground truth
    cmd_vel: cmd_vel                             # geometry_msgs/Twist, out
    plan: semnav/plan                            # nav_msgs/Path, out
    candidates: semnav/candidates                # semnav_msgs/CandidateSet, out (docs/INTERFACES.md)
    cost_image: semnav/cost_image                # sensor_msgs/Image mono8, out
    status: semnav/status                        # queryable: JSON status
    prompts: semnav/prompts                      # queryable: get / set classes and costs (JSON)
    goal_control: semnav/goal                    # queryable: get / set the goal (JSON)
    alive: semnav/alive                          # liveliness token while the runtime runs
  camera_transport: raw       # raw (camera) or compressed (camera_compressed)
  max_payload_bytes: 16777216 # [bytes] larger samples are refused and counted as oversize (RELIABILITY #7)
  transport_max_message_bytes: 67108864 # [bytes] zenoh's own limit (+ framing); beyond it samples vanish uncounted
  control_timeout_s: 2.0      # [s] a prompt or goal set waits this long for the runtime's verdict
  cmd_vel_type: Twist         # Twist, or TwistStamped (ROS 2 Jazzy diff_drive_controller; wall-clock stamp)
  cmd_vel_frame_id: base_link # TwistStamped's header.frame_id

recording:
  enabled: false
  directory: recordings         # relative to the working directory (systemd: StateDirectory)
  chunk_size_bytes: 262144      # [bytes] a chunk is finished once it outgrows this...
  chunk_max_s: 0.5              # [s] ...or once its oldest message is this old: the SIGKILL loss (<= 1)
  rotate_s: 300.0               # [s] a new file every 5 min
  compression: zstd             # zstd | lz4 | none (per chunk)
  queue_max_bytes: 67108864     # [bytes] writer queue; a message beyond it is dropped and counted

latency:
  mode: configured
  observation_s: 0.01
  generator_s: 0.10628
  segmentation_s: 0.398
  reevaluation_s: 0.003
  planner_s: 0.0

# --------------------------------------------------------------------------------------------------
# Simulator only (semnav.sim: `semnav mock`, evaluation, data generation; schema semnav/config/sim.py)
# --------------------------------------------------------------------------------------------------
sim:
  resolution_m: 0.1             # cell size of every world layer
  profile: campus               # key into profiles
  profiles:                     # world distributions; a new one is one block
    campus:
      size_m: 300.0             # side of the square world
      hill_amplitude_m: 1.5     # std of the low-frequency terrain height
      hill_scale_m: 40.0        # correlation length of the terrain
      path_spacing_m: 38.0      # grid spacing of the path-network nodes
      path_fraction: 0.7        # fraction of candidate path edges built
      path_width_m: [1.5, 4.0]  # uniform range of path widths
      path_surfaces: {tile: 0.55, pavement: 0.45}
      curb_fraction: 0.3        # of paths that get curbs on both sides
      ground_mix: {grass: 0.78, dirt: 0.14, sand: 0.08}
      buildings_per_ha: 1.2
      obstacles_per_ha: 6.0     # walls, holes, ditches, terraces with stairs
      trees_per_ha: 30.0
      bushes_per_ha: 25.0
      people: 12                # pedestrians walking the paths
      people_speed_mps: [0.8, 1.6]
    unseen:                     # the paper's unseen sector: 41% fewer paths, 30% more obstacles,
      size_m: 300.0             # 60% more vegetation, pavement and gravel instead of tiles
      hill_amplitude_m: 1.5
      hill_scale_m: 40.0
      path_spacing_m: 38.0
      path_fraction: 0.413
      path_width_m: [1.5, 4.0]
      path_surfaces: {pavement: 0.6, gravel: 0.4}
      curb_fraction: 0.3
      ground_mix: {grass: 0.78, dirt: 0.14, sand: 0.08}
      buildings_per_ha: 1.2
      obstacles_per_ha: 7.8
      trees_per_ha: 48.0
      bushes_per_ha: 40.0
      people: 12
      people_speed_mps: [0.8, 1.6]
  classes:                      # one block per class of semnav.sim.classes (ids fixed there): traversability,
                                # default cost, prompt class, height (< 0: a hole's depth) [m], looks, LiDAR intensity
    sky:
      {traversability: strict, cost: 4.0, prompt: sky, height_m: 0.0,
       color_rgb: [150, 185, 225], color_jitter: 0.08, texture: sky,
       texture_scale_m: 0.5, reflectivity: 0.0}
    pavement:
      {traversability: preferred, cost: 0.0, prompt: pavement, height_m: 0.0,
       color_rgb: [140, 140, 138], color_jitter: 0.08, texture: noise,
       texture_scale_m: 0.3, reflectivity: 0.3}
    tile:
      {traversability: preferred, cost: 0.0, prompt: pavement, height_m: 0.0,
       color_rgb: [176, 112, 92], color_jitter: 0.08, texture: tiles,
       texture_scale_m: 0.4, reflectivity: 0.3}
    gravel:
      {traversability: preferred, cost: 0.5, prompt: pavement, height_m: 0.0,
       color_rgb: [168, 158, 140], color_jitter: 0.18, texture: noise,
       texture_scale_m: 0.08, reflectivity: 0.3}
    grass:
      {traversability: soft, cost: 2.0, prompt: grass, height_m: 0.0,
       color_rgb: [84, 138, 56], color_jitter: 0.2, texture: blades,
       texture_scale_m: 0.15, reflectivity: 0.45}
    dirt:
      {traversability: soft, cost: 1.5, prompt: grass, height_m: 0.0,
       color_rgb: [128, 100, 72], color_jitter: 0.15, texture: noise,
       texture_scale_m: 0.4, reflectivity: 0.3}
    sand:
      {traversability: soft, cost: 2.0, prompt: grass, height_m: 0.0,
       color_rgb: [214, 192, 146], color_jitter: 0.08, texture: noise,
       texture_scale_m: 0.25, reflectivity: 0.3}
    curb:
      {traversability: soft, cost: 1.0, prompt: pavement, height_m: 0.12,
       color_rgb: [196, 196, 190], color_jitter: 0.08, texture: plain,
       texture_scale_m: 0.5, reflectivity: 0.3}
    bush:
      {traversability: strict, cost: 3.0, prompt: tree, height_m: 0.9,
       color_rgb: [52, 98, 42], color_jitter: 0.25, texture: leaves,
       texture_scale_m: 0.2, reflectivity: 0.4}
    tree:
      {traversability: strict, cost: 3.0, prompt: tree, height_m: 0.0,
       color_rgb: [96, 70, 48], color_jitter: 0.08, texture: bark,
       texture_scale_m: 0.1, reflectivity: 0.35}
    wall:
      {traversability: strict, cost: 3.0, prompt: wall, height_m: 1.2,
       color_rgb: [172, 162, 150], color_jitter: 0.08, texture: bricks,
       texture_scale_m: 0.3, reflectivity: 0.3}
    building:
      {traversability: strict, cost: 3.0, prompt: wall, height_m: 8.0,
       color_rgb: [205, 196, 180], color_jitter: 0.08, texture: stripes,
       texture_scale_m: 1.5, reflectivity: 0.5}
    stairs:
      {traversability: strict, cost: 3.0, prompt: stairs, height_m: 0.16,
       color_rgb: [168, 164, 158], color_jitter: 0.08, texture: stripes,
       texture_scale_m: 0.3, reflectivity: 0.3}
    hole:
      {traversability: strict, cost: 3.0, prompt: hole, height_m: -0.7,
       color_rgb: [62, 48, 36], color_jitter: 0.08, texture: noise,
       texture_scale_m: 0.3, reflectivity: 0.15}
    person:
      {traversability: strict, cost: 3.0, prompt: person, height_m: 1.75,
       color_rgb: [60, 70, 120], color_jitter: 0.08, texture: plain,
       texture_scale_m: 0.5, reflectivity: 0.3}
    canopy:
      {traversability: strict, cost: 3.0, prompt: tree, height_m: 0.0,
       color_rgb: [48, 100, 40], color_jitter: 0.3, texture: leaves,
       texture_scale_m: 0.35, reflectivity: 0.4}
  strict_cost: 3.0              # cost of strict classes and off-world cells in label cost maps
  trees:                        # a trunk (strict column) and a spheroid canopy above the robot [m]
    trunk_radius_m: [0.12, 0.3]
    canopy_radius_m: [1.5, 3.5]
    canopy_bottom_m: [2.2, 3.5] # above ground; the robot drives under it
    canopy_depth_m: [2.0, 5.0]
  odometry:                     # wheel odometry error model
    speed_noise: 0.02           # relative std of the measured linear speed
    yaw_rate_noise_radps: 0.01  # std of the measured yaw rate
    yaw_drift_radps: 0.002      # std of the constant gyro bias drawn per episode
    gps: false                  # publish a GPS-like absolute position
    gps_noise_m: 0.3
  collision_ends_episode: true  # touching a strict cell or a person
  lidar_step_m: 0.1             # ray-march step near the sensor (doubles past 20 m)
  lidar_no_return: drop         # drop | zeros | nan: rays with no return left out, or an organised cloud (Ouster: zeros)
  lidar_body_returns: 0         # returns from the robot's own body per scan ...
  lidar_body_point_m: [0.4, -0.35, 0.75]  # ... around this base-frame point [m]
  camera_max_range_m: 80.0
  fog_range_m: 120.0            # distance shading: half-way to the sky colour
