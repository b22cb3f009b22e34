# The gazemimic pipeline. Each stage is one `gazemimic` subcommand; settings come from params.yaml
# and each stage declares only the params sections it reads.
stages:
  simulate:
    foreach: ${scenarios}
    do:
      cmd: gazemimic simulate --scenario ${data.scenarios_dir}/${item}.yaml --out data/raw/sim/${item}
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - src/gazemimic/data/simulate.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/scenario.py
      params:
        - simulate
      outs:
        - data/raw/sim/${item}

  ingest:
    foreach: ${scenarios}
    do:
      cmd: gazemimic ingest --input ${data.raw_dir}/${item} --output ${data.interim_dir}/${item}
      deps:
        - ${data.raw_dir}/${item}
        - src/gazemimic/data/ingest.py
        - src/gazemimic/data/angles.py
      params:
        - ingest
      outs:
        - ${data.interim_dir}/${item}

  frames:
    foreach: ${scenarios}
    do:
      cmd: >-
        gazemimic frames --scenario ${data.scenarios_dir}/${item}.yaml
        --samples ${data.interim_dir}/${item}/samples.parquet --output ${data.processed_dir}/${item}
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.interim_dir}/${item}/samples.parquet
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/scenario.py
      params:
        - frames
        - labels.${item}
      outs:
        - ${data.processed_dir}/${item}/frames.parquet
      metrics:
        - ${data.processed_dir}/${item}/summary.json
      plots:
        - ${data.processed_dir}/${item}/yaw_mean_sd.png
        - ${data.processed_dir}/${item}/class_distribution.png
