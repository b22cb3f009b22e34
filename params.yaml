# gazemimic pipeline parameters. Every stage reads only its own sections (see dvc.yaml `params:`).
# the rooms of the paper's reproduction: every model of `models` cross-validated, evaluated and exported
scenarios: [scenario1, scenario2]
# every room with a study (simulate, ingest, frames, augment, and the robustness studies): `scenarios` and
# the rooms that only the entity pointer's transfer and pooled (leave-one-room-out) fits learn from.
# kitchen is a third room of our own design (data/scenarios/kitchen.yaml: 2 people, 4 objects, 16 columns)
studies: [scenario1, scenario2, kitchen]
# the paper's two networks (its reproduction) and our entity pointer (the one meant to generalise);
# this list drives the train/export/responses matrices and what evaluate and register read
models: [lstm, transformer, pointer]
transfer:
  # the pointer fit on each study alone (transfer-fit@...), re-targeted to each other study's room and scored
  # there (transfer@...), and fit on every study but one and scored on the one left out (pooled@...), under
  # simulate.behaviour and again under robustness.behaviours (robustness-transfer*, robustness-pooled);
  # [] when `models` has no pointer
  models: [pointer]
replay:
  model: pointer            # whose gaze the replay video draws (and, for the pointer, what it attends to)
robustness:
  # Every score above comes from participants who choose by a softmax over salience (simulate.behaviour),
  # which the pointer resembles. The stages robustness@<scenario>-<behaviour> simulate a study of each
  # scenario under another account of attention (race: a leaky competing-accumulator race,
  # gazemimic/data/race.py), ingest, frame and augment it, and train these models under time_block only
  # with the settings below (cv, train); robustness-report puts them beside the salience scores in
  # reports/robustness.md and models/robustness.json. [] = no robustness stages
  behaviours: [race]
  seed: 11                  # the robustness study's own simulation seed
  participants: null        # null = simulate.participants
  models: [lstm, pointer]   # each must be in `models`
  # training seeds per fold (null = cv.seeds, the main pipeline's 3): the conclusions this table draws
  # need the seed mean as much as results.md's do (one seed of the race LSTM moved 11.5 points SD);
  # measured on one torch thread of a busy 2-core machine, scenario 2 takes 292 s with three seeds
  # (113 s with one). Seed s fits with the main pipeline's fit seeds of seed s
  seeds: null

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
  # how participants choose what to look at: salience (a softmax over salience at every re-decision, the
  # default) or race (a leaky competing-accumulator race; gazemimic/data/race.py). The robustness stages
  # simulate the other account themselves (robustness.behaviours)
  behaviour: salience

ingest:
  # More than this share of quarantined files fails the stage (a sign the profile is wrong).
  max_bad_fraction: 0.25
  # A file that loses more than this share of its rows is kept but marked degraded (a WARNING).
  max_drop_fraction: 0.2
  # Decompressed megabytes one log may have; a bigger one (a gzip bomb, a video) is quarantined unread.
  max_file_mb: 512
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

# How a run uses this machine and what it prints: no stage tracks this section, so changing it reruns
# nothing. The thread count is not bit-neutral: torch sums in another order on another count (the
# trained weights differ in their last bits, measured for the LSTM and the Transformer), so a run
# reproduces another's metrics exactly only on the same count.
machine:
  # torch intra-op threads on CPU (0 = torch's default, one per core). 1: the models are small, and
  # torch's OpenMP threads spin-wait for each other, so one other busy process on the 2 cores makes
  # 2 threads catastrophic (measured, one fit side by side, scenario2 time_block fold 0, while another
  # training ran: LSTM 10 s with 1 thread against 286 s with 2, the pointer 26 s against 338 s).
  threads: 1
  # A stage's fits (folds, seeds, the final fit) run side by side in this many worker processes, each
  # with `threads` torch threads: 0 = one per CPU core, 1 = one after another in the stage's process.
  # A fit gives the same bits in either (seeded on its own, same thread count), so this changes the
  # wall time only; see gazemimic/training/fits.py
  processes: 0
  progress_bar: true

frames:
  max_gap_s: 0.5            # a longer gap in a log leaves its steps missing, never interpolated
  min_coverage: 0.8         # participants covering less of the scenario are excluded

windows:
  length: 30                # 3 s of 0.1 s steps, as in the paper
  # Use every stride-th end step. Inputs are scene-only, so windows ending at neighbouring steps are
  # nearly identical; stride 15 (one window per 1.5 s per participant) keeps every participant and
  # every situation of a few seconds while cutting training time fifteenfold (the paper profile: 1).
  stride: 15

# Overrides of a scenario's gaze classes, e.g. `scenario1: {edges: [-90, -45, 0, 45, 90]}`. A scenario
# file gives its own (`class_edges_deg`): a new room needs its file and its name in `scenarios`, no more.
labels: {}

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
# The default profile is sized so that `make repro` (both scenarios, the three models, three protocols,
# final fits, robustness) finishes in under 60 minutes on a 2-core CPU (43 min 53 s from a clean clone,
# measured, fits two at a time: machine.processes), where the LSTM trains at ~3,000 and the
# Transformer at ~1,000 windows/s a core: stride 15, 4 folds (13 fits per scenario and model), at most 10
# epochs with patience 3, batch 128. The paper profile (every window, 10 folds, 100 epochs, patience 10, Keras's batch 32) is one
# command on a GPU machine:
#   dvc exp run -S windows.stride=1 -S cv.k=10 -S train.max_epochs=100 -S train.patience=10 \
#               -S train.batch_size=32 -S train.accelerator=auto
# What the default gives up, measured on scenario2 / LSTM / time_block over the same 10 folds:
# test top-1 27.4 +- 15.8% (default training settings, 2 min) against 36.2 +- 17.1% (paper profile,
# 129 min on one CPU thread); with the default's 4 folds, 19.5 +- 5.3%. Both stay below the
# stimulus heuristic (~40-46%) on unseen time blocks; the ceiling there is 76%.
cv:
  protocols: [time_block, participant, window]   # all are run and reported
  default: time_block       # the paper's protocol (as read from the predecessor code); used for the final fit
  k: 4
  val_fraction: 0.15        # validation carved from the training part (time block / participants / windows)
  seed: 7
  # training seeds of the default protocol's folds (one seed cannot carry a conclusion: the scenario-2
  # LSTM moved 19.5 / 14.5 / 25.3% over three); results.md gives the SD over seeds beside the SD over
  # folds, and the registry promotes on the mean over seeds
  seeds: 3
  one_seed: [transformer]   # kept at one seed: it costs 5x the LSTM's time a fold (labelled in results.md)
  # The paper's protocol as its predecessor code runs it, leaks included, for the LSTM and the
  # Transformer: the same time_block folds, training parts, seeds and epochs, but the scaler fitted on
  # every window before splitting and early stopping (best weights restored) on the *test* block.
  # Reported as its own rows, `time_block (paper-leaky)`, to show what the leaks add; never promoted on.
  paper_leaky: true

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
  # train.batch_size is the global batch: under ddp each of the world's processes takes its share.
  # The entity pointer's own fit settings: it trains on soft targets, one row per distinct window end
  # step of the training part (every step, not every stride-th; clear of the held-out windows under
  # time_block) with the training participants' class distribution there as its target: ~2,000 rows
  # and ~3.8k parameters, so more and cheaper epochs than the paper's networks (a few seconds a fold).
  pointer:
    max_epochs: 100
    patience: 20
    batch_size: 128
    lr: 0.003
    hidden: 16                # scorer width: 16 generalised better than 32/64 on unseen time blocks (3 seeds)
    monitor: val_loss         # early stopping and restored weights follow the soft-target loss (see config.py)

mlflow:
  # MLFLOW_TRACKING_URI if set, else the embedded sqlite:///mlflow.db at the repo root
  experiment_prefix: gazemimic-

registry:
  # `gazemimic register`: the best new version of each scenario's registered model (gazemimic-<scenario>)
  # takes the alias `challenger`; it takes `champion` only if it beats the current champion by min_gain.
  promote_metric: test_top1   # a key of models/<s>/<m>/metrics.json (dotted for nested); higher is better
  min_gain: 0.01

runtime:
  # `gazemimic robot` (the NAO/Kinect loop): it reads only this section and falls back to these defaults
  # when no params.yaml is present (the runtime container has none). What each key means, its unit and
  # its range: RuntimeParams in src/gazemimic/config.py (one `description` per field).
  hz: 10
  max_yaw_deg: 119.5
  max_pitch_deg: 25
  head_height_m: 0.0
  max_speed_deg_s: 120
  min_move_s: 0.3
  deadband_deg: 2.0
  top_k_min_ratio: 0.5
  aim: entity
  aim_margin_deg: 20
  silence_timeout_s: 1.0
  silence_hold_s: 1.0
  max_people: 16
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
  udp_allow_from: []

package:
  # `gazemimic package` (the dvc stage `package`): the robot runtime image, built with docker (when its
  # daemon answers), else podman, else buildah, tagged <tag_prefix>:<version>-<scenario>.
  # base_image: auto = python:3.11-slim when its registry answers, else the local Debian bookworm base
  # (gazemimic base-image, made once and reused); or any image, e.g. localhost/gazemimic-base:bookworm.
  base_image: auto
  # whose registered model: a scenario of `scenarios`, or pooled (gazemimic-pooled: the pointer fit on every
  # study, laid out for `room`)
  scenario: scenario2
  model: champion           # champion (the registry's, models/registry.json) | lstm | transformer | pointer
  # the room the pooled pointer is laid out for (stage pooled-export): any room file, with a study or not
  room: data/rooms/lab.yaml
  tag_prefix: gazemimic-runtime
  # image variants built beside the default image, each by the stage package-variant@<variant> into
  # models/image-<variant>/: [ros2] = also the ROS 2 image (Cyclone DDS, `--perception ros2: --robot ros2:`,
  # tagged <prefix>:<version>-<scenario>-ros2); [] = the default image only
  variants: []
