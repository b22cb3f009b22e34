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
        - windows.length
        - labels.${item}
      outs:
        - ${data.processed_dir}/${item}/frames.parquet
      metrics:
        - ${data.processed_dir}/${item}/summary.json
      plots:
        - ${data.processed_dir}/${item}/yaw_mean_sd.png
        - ${data.processed_dir}/${item}/class_distribution.png

  augment:
    foreach: ${scenarios}
    do:
      cmd: >-
        gazemimic augment --scenario ${data.scenarios_dir}/${item}.yaml
        --frames ${data.processed_dir}/${item}/frames.parquet --output ${data.processed_dir}/${item}/augment
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.processed_dir}/${item}/frames.parquet
        - src/gazemimic/training/augment.py
      params:
        - windows
        - augment
        - labels.${item}
      outs:
        - ${data.processed_dir}/${item}/augment/augmented.npz
      metrics:
        - ${data.processed_dir}/${item}/augment/augment_counts.json
      plots:
        - ${data.processed_dir}/${item}/augment/augment_classes.png

  train:
    matrix:
      scenario: ${scenarios}
      model: [lstm, transformer]
    cmd: >-
      gazemimic train --scenario ${data.scenarios_dir}/${item.scenario}.yaml --model ${item.model}
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet
      --augmented ${data.processed_dir}/${item.scenario}/augment/augmented.npz
      --out models/${item.scenario}/${item.model}
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - ${data.processed_dir}/${item.scenario}/augment/augmented.npz
      - src/gazemimic/training
      - src/gazemimic/models
    params:
      - windows
      - augment
      - cv
      - train
      - mlflow
      - labels.${item.scenario}
    outs:
      - models/${item.scenario}/${item.model}/model.ckpt
      - models/${item.scenario}/${item.model}/predictions.parquet
      - models/${item.scenario}/${item.model}/train.json

  evaluate:
    cmd: gazemimic evaluate --models models --reports reports
    deps:
      - models/scenario1/lstm/predictions.parquet
      - models/scenario1/transformer/predictions.parquet
      - models/scenario2/lstm/predictions.parquet
      - models/scenario2/transformer/predictions.parquet
      - models/scenario1/lstm/train.json
      - models/scenario1/transformer/train.json
      - models/scenario2/lstm/train.json
      - models/scenario2/transformer/train.json
      - data/scenarios
      - src/gazemimic/evaluation
    params:
      - scenarios
      - windows.length
      - cv.protocols
      - cv.default
      - labels
    outs:
      - reports/results.md
    metrics:
      - models/scenario1/lstm/metrics.json
      - models/scenario1/transformer/metrics.json
      - models/scenario2/lstm/metrics.json
      - models/scenario2/transformer/metrics.json
    plots:
      - models/scenario1/lstm/folds.csv:
          x: fold
          y: test_top1
          template: linear
      - models/scenario1/transformer/folds.csv:
          x: fold
          y: test_top1
          template: linear
      - models/scenario2/lstm/folds.csv:
          x: fold
          y: test_top1
          template: linear
      - models/scenario2/transformer/folds.csv:
          x: fold
          y: test_top1
          template: linear
      - models/scenario1/lstm/confusion.csv:
          x: actual
          y: predicted
          template: confusion
      - models/scenario1/transformer/confusion.csv:
          x: actual
          y: predicted
          template: confusion
      - models/scenario2/lstm/confusion.csv:
          x: actual
          y: predicted
          template: confusion
      - models/scenario2/transformer/confusion.csv:
          x: actual
          y: predicted
          template: confusion
      - models/scenario1/lstm/confusion_time_block.png
      - models/scenario1/transformer/confusion_time_block.png
      - models/scenario2/lstm/confusion_time_block.png
      - models/scenario2/transformer/confusion_time_block.png

  export:
    matrix:
      scenario: ${scenarios}
      model: [lstm, transformer]
    cmd: >-
      gazemimic export --checkpoint models/${item.scenario}/${item.model}/model.ckpt
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet --out models/${item.scenario}/${item.model}
    deps:
      - models/${item.scenario}/${item.model}/model.ckpt
      - models/${item.scenario}/${item.model}/metrics.json
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - src/gazemimic/export
      - src/gazemimic/models/onnx_export.py
      - src/gazemimic/runtime/card.py
    outs:
      - models/${item.scenario}/${item.model}/model.onnx
      - models/${item.scenario}/${item.model}/model.json
    metrics:
      - models/${item.scenario}/${item.model}/parity.json

  # what the runtime does with each exported model on its own scenario's replay (in sample: the final
  # fit saw this timeline), beside what each human participant did
  responses:
    matrix:
      scenario: ${scenarios}
      model: [lstm, transformer]
    cmd: >-
      gazemimic responses --model models/${item.scenario}/${item.model}/model.onnx
      --scenario ${data.scenarios_dir}/${item.scenario}.yaml
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet
      --out models/${item.scenario}/${item.model}/responses.json
    deps:
      - models/${item.scenario}/${item.model}/model.onnx
      - models/${item.scenario}/${item.model}/model.json
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - src/gazemimic/analysis/responses.py
      - src/gazemimic/runtime
    params:
      - runtime
    outs:
      - models/${item.scenario}/${item.model}/responses_events.json
    metrics:
      - models/${item.scenario}/${item.model}/responses.json

  # the paper's Figs. 10/13: a top-down replay of each scenario with the LSTM's gaze and the humans'
  replay:
    foreach: ${scenarios}
    do:
      cmd: >-
        gazemimic replay-video --scenario ${data.scenarios_dir}/${item}.yaml
        --model models/${item}/lstm/model.onnx --frames ${data.processed_dir}/${item}/frames.parquet
        --out reports/${item}/replay.gif
      deps:
        - models/${item}/lstm/model.onnx
        - models/${item}/lstm/model.json
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.processed_dir}/${item}/frames.parquet
        - src/gazemimic/analysis/replay_video.py
      outs:
        - reports/${item}/replay.gif
      plots:
        - reports/${item}/replay_strip.png

  register:
    cmd: gazemimic register --models models
    deps:
      - models/scenario1/lstm/model.onnx
      - models/scenario1/transformer/model.onnx
      - models/scenario2/lstm/model.onnx
      - models/scenario2/transformer/model.onnx
      - models/scenario1/lstm/model.json
      - models/scenario1/transformer/model.json
      - models/scenario2/lstm/model.json
      - models/scenario2/transformer/model.json
      - src/gazemimic/export/registry.py
    params:
      - scenarios
      - registry
      - mlflow.experiment_prefix
    outs:
      - models/registry.json

  package:
    cmd: gazemimic package --out models/image
    deps:
      - Dockerfile
      - .dockerignore
      - pyproject.toml
      - constraints.txt
      - README.md
      - src/gazemimic
      - models/registry.json
    params:
      - package
    outs:
      - models/image/${package.scenario}.oci.tar
    metrics:
      - models/image/image.json
