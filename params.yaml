seed: 7
scenarios:
- scenario1
- scenario2
data:
  scenarios_dir: data/scenarios
  raw_dir: data/raw/sim
  interim_dir: data/interim
  processed_dir: data/processed
simulate:
  participants: 9
  seed: 7
  damaged_files: true
ingest:
  max_bad_fraction: 0.25
  format:
    delimiter: auto
    header: true
    skip_rows: 0
    columns:
      time: time_s
      yaw: yaw_deg
      pitch: pitch_deg
      roll: roll_deg
      tracked: tracked
    time_unit: s
    angle_unit: deg
    time_origin: first_sample
    yaw_offset_deg: 0
frames:
  max_gap_s: 0.5
  min_coverage: 0.8
windows:
  length: 30
  stride: 30
labels:
  scenario1:
    edges:
    - -90
    - -60
    - -30
    - 0
    - 30
    - 60
    - 90
  scenario2:
    edges:
    - -90
    - -64
    - -38
    - -13
    - 13
    - 38
    - 64
    - 90
augment:
  max_shift: 3
  noise_std: 0.05
  pool_factor: 2.0
  tolerance: 0.05
  seed: 7
cv:
  protocols:
  - time_block
  - participant
  - window
  default: time_block
  k: 2
  val_fraction: 0.15
  seed: 7
train:
  max_epochs: 1
  patience: 1
  batch_size: 64
  lr: 0.001
  seed: 7
  accelerator: cpu
  devices: 1
  strategy: auto
  num_nodes: 1
  threads: 0
  progress_bar: false
mlflow:
  experiment_prefix: gazemimic-
registry:
  promote_metric: test_top1
  min_gain: 0.01
runtime:
  hz: 10
  max_yaw_deg: 119.5
  max_speed_deg_s: 120
  min_move_s: 0.3
  deadband_deg: 2.0
  top_k_min_ratio: 0.5
  silence_timeout_s: 1.0
  silence_hold_s: 1.0
  slot_hysteresis_deg: 8.0
  moving_speed_m_s: 0.2
  moving_window_s: 0.4
  waving_window_s: 1.2
  waving_min_amplitude_m: 0.08
  waving_min_reversals: 2
  pointing_elbow_deg: 150
  pointing_min_raise_deg: 40
  pointing_target_max_deg: 30
  speaking_confidence: 0.5
  speaking_max_deg: 15
  speaking_hold_s: 0.3
  sound_min_separation_deg: 25
  sound_object_max_deg: 45
  object_event_hold_s: 0.5
  entering_edge_deg: 25
  entering_s: 3.0
  conversation_window_s: 2.5
  reconnect_initial_s: 0.25
  reconnect_max_s: 5.0
  udp_max_per_step: 512
package:
  base_image: auto
  scenario: scenario2
  model: champion
  tag_prefix: gazemimic-runtime
