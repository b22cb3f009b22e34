# gazemimic pipeline parameters. Every stage reads only its own sections (see dvc.yaml `params:`).
seed: 7
scenarios: [scenario1, scenario2]

data:
  scenarios_dir: data/scenarios
  # One sub-folder per scenario with one log per participant. The default is the simulated study that
  # the `simulate` stage writes; a lab points this at its own logs (and `dvc add`s that folder).
  raw_dir: data/raw/sim
  interim_dir: data/interim
  processed_dir: data/processed

simulate:
  participants: 41          # as in the paper's study
  seed: 7
  damaged_files: true       # each study carries a deterministic handful of damaged logs

ingest:
  # More than this share of quarantined files fails the stage (a sign the profile is wrong).
  max_bad_fraction: 0.25
  # The format profile of the logs in data.raw_dir: a mapping like this one, or the path of a
  # profile file such as data/formats/quest2_center_eye.yaml.
  format:
    delimiter: auto
    header: true
    skip_rows: 0
    columns:
      time: time_s
      yaw: yaw_deg          # Unity eulerAngles.y
      pitch: pitch_deg      # eulerAngles.x
      roll: roll_deg        # eulerAngles.z
      tracked: tracked
    time_unit: s
    angle_unit: deg
    time_origin: first_sample
    yaw_offset_deg: 0

frames:
  max_gap_s: 0.5            # a longer gap in a log leaves its steps missing, never interpolated
  min_coverage: 0.8         # participants covering less of the scenario are excluded

windows:
  length: 30                # 3 s of 0.1 s steps, as in the paper
  # Use every stride-th end step. Inputs are scene-only, so windows ending at neighbouring steps are
  # nearly identical; stride 15 (one window per 1.5 s per participant) keeps every participant and
  # every situation of a few seconds while cutting training time fifteenfold (the paper profile: 1).
  stride: 15

labels:
  # Class edges in degrees (signed, 0 = ahead, + = right). Yaw beyond the outer edges falls in the
  # outer classes. The paper gives the class counts (6 and 7) but not the edges: these are ours.
  scenario1:
    edges: [-90, -60, -30, 0, 30, 60, 90]
  scenario2:
    edges: [-90, -64, -38, -13, 13, 38, 64, 90]

augment:
  # Class balancing, as the paper did. Every original window of a class that is rarer than the
  # largest class gets jittered copies: the stimulus sequence shifted by up to max_shift steps
  # (the label kept) plus Gaussian feature noise. `pool_factor` makes more copies than global
  # balancing needs, so that each CV fold can balance its own training part from the copies of its
  # own training windows only.
  max_shift: 3
  noise_std: 0.05
  pool_factor: 2.0
  tolerance: 0.05           # balanced = every class within 5% of the largest after augmentation
  seed: 7

# --- training -------------------------------------------------------------------------------------
# The default profile is sized so that `make repro` (both scenarios, both models, three protocols,
# final fits) finishes in under 60 minutes on a 2-core CPU, where the LSTM trains at ~3,000 and the
# Transformer at ~700 windows/s: stride 15, 4 folds (13 fits per scenario and model), at most 10
# epochs with patience 3, batch 128. The paper profile (every window, 10 folds, 100 epochs, patience 10, Keras's batch 32) is one
# command on a GPU machine:
#   dvc exp run -S windows.stride=1 -S cv.k=10 -S train.max_epochs=100 -S train.patience=10 \
#               -S train.batch_size=32 -S train.accelerator=auto
cv:
  protocols: [time_block, participant, window]   # all are run and reported
  default: time_block       # the paper's protocol (as read from the predecessor code); used for the final fit
  k: 4
  val_fraction: 0.15        # validation carved from the training part (time block / participants / windows)
  seed: 7

train:
  max_epochs: 10
  patience: 3               # EarlyStopping on validation top-1 accuracy; best weights restored
  batch_size: 128
  lr: 0.001                 # Adam, as in the paper
  seed: 7
  # passed straight to lightning.Trainer: a lab that outgrows one machine sets devices/strategy (ddp)
  # /num_nodes; folds also run side by side with `dvc exp run --queue`.
  accelerator: cpu
  devices: 1
  strategy: auto
  num_nodes: 1
  threads: 0                # torch intra-op threads on CPU (0 = torch's default)
  progress_bar: true

mlflow:
  # MLFLOW_TRACKING_URI if set, else the embedded sqlite:///mlflow.db at the repo root
  experiment_prefix: gazemimic-
