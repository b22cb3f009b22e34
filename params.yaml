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
  window: 30                # 3 s of 0.1 s steps, as in the paper

labels:
  # Class edges in degrees (signed, 0 = ahead, + = right). Yaw beyond the outer edges falls in the
  # outer classes. The paper gives the class counts (6 and 7) but not the edges: these are ours.
  scenario1:
    edges: [-90, -60, -30, 0, 30, 60, 90]
  scenario2:
    edges: [-90, -64, -38, -13, 13, 38, 64, 90]
