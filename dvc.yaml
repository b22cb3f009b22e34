# The gazemimic pipeline. Each stage is one `gazemimic` subcommand; settings come from params.yaml
# and each stage declares only the params sections it reads. A stage's `- src/...` deps are the code
# its command runs (the import closure of its gazemimic.stages module; package adds what its image
# ships), written by scripts/dvc-code-deps and held to the code by tests/test_dvc_deps.py.
stages:
  simulate:
    foreach: ${studies}
    do:
      cmd: gazemimic simulate --scenario ${data.scenarios_dir}/${item}.yaml --out data/raw/sim/${item}
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/portable.py
        - src/gazemimic/data/race.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/simulate.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/simulate.py
        - src/gazemimic/tracking.py
      params:
        - simulate
      outs:
        - data/raw/sim/${item}

  ingest:
    foreach: ${studies}
    do:
      cmd: gazemimic ingest --input ${data.raw_dir}/${item} --output ${data.interim_dir}/${item}
      deps:
        - ${data.raw_dir}/${item}
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/ingest
        - src/gazemimic/errors.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/ingest.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/tracking.py
      params:
        - ingest
      outs:
        - ${data.interim_dir}/${item}

  frames:
    foreach: ${studies}
    do:
      cmd: >-
        gazemimic frames --scenario ${data.scenarios_dir}/${item}.yaml
        --samples ${data.interim_dir}/${item}/samples.parquet --output ${data.processed_dir}/${item}
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.interim_dir}/${item}/samples.parquet
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/frames.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/tracking.py
      params:
        - frames
        - windows.length
        - labels
      outs:
        - ${data.processed_dir}/${item}/frames.parquet
      metrics:
        - ${data.processed_dir}/${item}/summary.json
      plots:
        - ${data.processed_dir}/${item}/yaw_mean_sd.png
        - ${data.processed_dir}/${item}/class_distribution.png

  augment:
    foreach: ${studies}
    do:
      cmd: >-
        gazemimic augment --scenario ${data.scenarios_dir}/${item}.yaml
        --frames ${data.processed_dir}/${item}/frames.parquet --output ${data.processed_dir}/${item}/augment
      deps:
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.processed_dir}/${item}/frames.parquet
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/augment.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/tracking.py
        - src/gazemimic/training/__init__.py
        - src/gazemimic/training/augment.py
      params:
        - windows
        - augment
        - labels
      outs:
        - ${data.processed_dir}/${item}/augment/augmented.npz
      metrics:
        - ${data.processed_dir}/${item}/augment/augment_counts.json
      plots:
        - ${data.processed_dir}/${item}/augment/augment_classes.png

  train:
    matrix:
      scenario: ${scenarios}
      model: ${models}
    cmd: >-
      gazemimic train --scenario ${data.scenarios_dir}/${item.scenario}.yaml --model ${item.model}
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet
      --augmented ${data.processed_dir}/${item.scenario}/augment/augmented.npz
      --out models/${item.scenario}/${item.model}
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - ${data.processed_dir}/${item.scenario}/augment/augmented.npz
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/models/__init__.py
      - src/gazemimic/models/checkpoint.py
      - src/gazemimic/models/lstm.py
      - src/gazemimic/models/memory.py
      - src/gazemimic/models/pointer.py
      - src/gazemimic/models/transformer.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/train.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/augment.py
      - src/gazemimic/training/datamodule.py
      - src/gazemimic/training/fit.py
      - src/gazemimic/training/fits.py
      - src/gazemimic/training/module.py
      - src/gazemimic/training/splits.py
      - src/gazemimic/training/train.py
    params:
      - windows
      - augment
      - cv
      - train
      - mlflow
      - labels
    outs:
      - models/${item.scenario}/${item.model}/model.ckpt
      - models/${item.scenario}/${item.model}/predictions.parquet
      - models/${item.scenario}/${item.model}/train.json

  # one model's fold predictions scored beside the baselines and the consensus ceiling (and logged into
  # its training runs); its scores also go to reports/scores/<scenario>-<model>.json for `results`
  evaluate:
    matrix:
      scenario: ${scenarios}
      model: ${models}
    cmd: >-
      gazemimic evaluate --scenario ${item.scenario} --model ${item.model} --models models --reports reports
    deps:
      - models/${item.scenario}/${item.model}/predictions.parquet
      - models/${item.scenario}/${item.model}/train.json
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/evaluate.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/report.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/evaluate.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/tracking.py
    params:
      - data.scenarios_dir
      - windows.length
      - cv.protocols
      - cv.default
      - cv.paper_leaky
      - labels
    outs:
      - reports/scores/${item.scenario}-${item.model}.json
    metrics:
      - models/${item.scenario}/${item.model}/metrics.json
    plots:
      - models/${item.scenario}/${item.model}/folds.csv:
          x: fold
          y: test_top1
          template: linear
      - models/${item.scenario}/${item.model}/confusion.csv:
          x: actual
          y: predicted
          template: confusion
      - models/${item.scenario}/${item.model}/confusion_${cv.default}.png

  # the paper-layout table of every scenario and model of params, from the evaluate stages' handoffs
  # (DVC cannot list params-driven paths in deps: the folder holds exactly those files)
  results:
    cmd: gazemimic report --reports reports
    deps:
      - reports/scores
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/report.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/report.py
      - src/gazemimic/tracking.py
    params:
      - scenarios
      - models
      - cv.protocols
      - cv.default
      - cv.k
      - cv.seeds
      - cv.one_seed
      - cv.paper_leaky
      - windows.stride
      - train.max_epochs
      - train.patience
      - train.batch_size
      - train.pointer
    outs:
      - reports/results.md

  export:
    matrix:
      scenario: ${scenarios}
      model: ${models}
    cmd: >-
      gazemimic export --checkpoint models/${item.scenario}/${item.model}/model.ckpt
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet --out models/${item.scenario}/${item.model}
      --manifest models/exports/${item.scenario}-${item.model}.json
    deps:
      - models/${item.scenario}/${item.model}/model.ckpt
      - models/${item.scenario}/${item.model}/metrics.json
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/export.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/splits.py
    params:
      - data.scenarios_dir
    outs:
      - models/${item.scenario}/${item.model}/model.onnx
      - models/${item.scenario}/${item.model}/model.json
      # {scenario, model, onnx, card, onnx_sha256, card_sha256}: the handoff `register` reads
      - models/exports/${item.scenario}-${item.model}.json
    metrics:
      - models/${item.scenario}/${item.model}/parity.json

  # what the runtime does with each exported model on its own scenario's replay (in sample: the final
  # fit saw this timeline), beside what each human participant did
  responses:
    matrix:
      scenario: ${scenarios}
      model: ${models}
    cmd: >-
      gazemimic responses --model models/${item.scenario}/${item.model}/model.onnx
      --scenario ${data.scenarios_dir}/${item.scenario}.yaml
      --frames ${data.processed_dir}/${item.scenario}/frames.parquet
      --truth data/raw/sim/${item.scenario}/truth.parquet
      --out models/${item.scenario}/${item.model}/responses.json
    deps:
      - models/${item.scenario}/${item.model}/model.onnx
      - models/${item.scenario}/${item.model}/model.json
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - ${data.processed_dir}/${item.scenario}/frames.parquet
      - data/raw/sim/${item.scenario}/truth.parquet
      - src/gazemimic/__init__.py
      - src/gazemimic/analysis/__init__.py
      - src/gazemimic/analysis/gaze.py
      - src/gazemimic/analysis/responses.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/app.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/clock.py
      - src/gazemimic/runtime/endpoints.py
      - src/gazemimic/runtime/features.py
      - src/gazemimic/runtime/loop.py
      - src/gazemimic/runtime/messages.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/runtime/people.py
      - src/gazemimic/runtime/perception.py
      - src/gazemimic/runtime/perception_frame.py
      - src/gazemimic/runtime/robots.py
      - src/gazemimic/runtime/ros2
      - src/gazemimic/runtime/rules.py
      - src/gazemimic/runtime/smoothing.py
      - src/gazemimic/runtime/sources.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/responses.py
      - src/gazemimic/tracking.py
    params:
      - runtime
    outs:
      - models/${item.scenario}/${item.model}/responses_events.json
    metrics:
      - models/${item.scenario}/${item.model}/responses.json

  # the paper's Figs. 10/13: a top-down replay of each scenario with a model's gaze (replay.model; the
  # pointer's also says what it attends to) and the humans'; the robot's gaze is the runtime loop's,
  # replayed offline as in `responses`
  replay:
    foreach: ${scenarios}
    do:
      cmd: >-
        gazemimic replay-video --scenario ${data.scenarios_dir}/${item}.yaml
        --model models/${item}/${replay.model}/model.onnx --frames ${data.processed_dir}/${item}/frames.parquet
        --out reports/${item}/replay.gif
      deps:
        - models/${item}/${replay.model}/model.onnx
        - models/${item}/${replay.model}/model.json
        - ${data.scenarios_dir}/${item}.yaml
        - ${data.processed_dir}/${item}/frames.parquet
        - src/gazemimic/__init__.py
        - src/gazemimic/analysis/__init__.py
        - src/gazemimic/analysis/gaze.py
        - src/gazemimic/analysis/replay_video.py
        - src/gazemimic/analysis/responses.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/runtime/__init__.py
        - src/gazemimic/runtime/app.py
        - src/gazemimic/runtime/card.py
        - src/gazemimic/runtime/clock.py
        - src/gazemimic/runtime/endpoints.py
        - src/gazemimic/runtime/features.py
        - src/gazemimic/runtime/loop.py
        - src/gazemimic/runtime/messages.py
        - src/gazemimic/runtime/onnx_session.py
        - src/gazemimic/runtime/people.py
        - src/gazemimic/runtime/perception.py
        - src/gazemimic/runtime/perception_frame.py
        - src/gazemimic/runtime/robots.py
        - src/gazemimic/runtime/ros2
        - src/gazemimic/runtime/rules.py
        - src/gazemimic/runtime/smoothing.py
        - src/gazemimic/runtime/sources.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/replay_video.py
        - src/gazemimic/tracking.py
      params:
        - runtime
      outs:
        - reports/${item}/replay.gif
      plots:
        - reports/${item}/replay_strip.png

  # the entity pointer fit on one room's study alone (final fit, no cross-validation): what every
  # transfer@ direction re-targets
  transfer-fit:
    matrix:
      model: ${transfer.models}
      room: ${studies}
    cmd: >-
      gazemimic pool --rooms ${item.room} --behaviour ${simulate.behaviour}
      --out models/transfer/fits/${simulate.behaviour}/${item.room}
    deps:
      - ${data.scenarios_dir}/${item.room}.yaml
      - ${data.processed_dir}/${item.room}/frames.parquet
      - ${data.processed_dir}/${item.room}/augment/augmented.npz
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/pool.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/pool.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training
    params:
      - data.scenarios_dir
      - data.processed_dir
      - augment
      - simulate.behaviour
      - windows
      - cv
      - train
      - mlflow
      - labels
    outs:
      - models/transfer/fits/${simulate.behaviour}/${item.room}

  # that pointer re-targeted to another study's room (its scenario file alone, no retraining) and scored
  # on that study's frames beside its heuristic and ceiling; <s>-<s> is the in-sample check that
  # re-targeting to its own room is its own model
  transfer:
    matrix:
      model: ${transfer.models}
      from: ${studies}
      to: ${studies}
    cmd: >-
      gazemimic transfer --model models/transfer/fits/${simulate.behaviour}/${item.from}/model.ckpt
      --scenario ${data.scenarios_dir}/${item.to}.yaml --frames ${data.processed_dir}/${item.to}/frames.parquet
      --behaviour ${simulate.behaviour} --out models/transfer/${simulate.behaviour}/${item.from}-${item.to}
    deps:
      - models/transfer/fits/${simulate.behaviour}/${item.from}/model.ckpt
      - ${data.scenarios_dir}/${item.to}.yaml
      - ${data.processed_dir}/${item.to}/frames.parquet
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/transfer.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/splits.py
    params:
      - windows
      - labels
    outs:
      - models/transfer/${simulate.behaviour}/${item.from}-${item.to}

  # leave one room out: one pointer fit on every other study at once (the scorer shared, each room read
  # through its own layout), re-targeted to the room left out and scored on its study. It reads every
  # study's frames and augment pool (data/processed/<room>/...): the folder is its dep
  pooled:
    matrix:
      model: ${transfer.models}
      room: ${studies}
    cmd: >-
      gazemimic pool --leave-out ${item.room} --behaviour ${simulate.behaviour}
      --out models/transfer/${simulate.behaviour}/pooled-${item.room}
    deps:
      - ${data.scenarios_dir}
      - ${data.processed_dir}
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/pool.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/pool.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training
    params:
      - data.scenarios_dir
      - data.processed_dir
      - augment
      - studies
      - simulate.behaviour
      - windows
      - cv
      - train
      - mlflow
      - labels
    outs:
      - models/transfer/${simulate.behaviour}/pooled-${item.room}

  # the pointer fit on every study at once: the one that serves a room with no study (pooled-export)
  pooled-fit:
    foreach: ${transfer.models}
    do:
      cmd: gazemimic pool --all --behaviour ${simulate.behaviour} --out models/pooled/${item}
      deps:
        - ${data.scenarios_dir}
        - ${data.processed_dir}
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/evaluation/__init__.py
        - src/gazemimic/evaluation/baselines.py
        - src/gazemimic/evaluation/metrics.py
        - src/gazemimic/evaluation/pool.py
        - src/gazemimic/evaluation/transfer.py
        - src/gazemimic/export/__init__.py
        - src/gazemimic/export/onnx_model.py
        - src/gazemimic/export/pointer_graph.py
        - src/gazemimic/export/retarget.py
        - src/gazemimic/export/stage.py
        - src/gazemimic/models
        - src/gazemimic/runtime/__init__.py
        - src/gazemimic/runtime/card.py
        - src/gazemimic/runtime/onnx_session.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/pool.py
        - src/gazemimic/tracking.py
        - src/gazemimic/training
      params:
        - data.scenarios_dir
        - data.processed_dir
        - augment
        - studies
        - simulate.behaviour
        - windows
        - cv
        - train
        - mlflow
        - labels
      outs:
        - models/pooled/${item}/model.ckpt
        - models/pooled/${item}/fit.json

  # ... laid out for package.room (a room file that may have no study), with the parity check, card and
  # manifest of export; its metrics.json holds the leave-one-room-out mean of the pooled@ results, what
  # register promotes the registered model gazemimic-pooled on
  pooled-export:
    foreach: ${transfer.models}
    do:
      cmd: >-
        gazemimic pooled-export --model models/pooled/${item}/model.ckpt --room ${package.room}
        --scores models/transfer/${simulate.behaviour} --out models/pooled/${item}
        --manifest models/exports/pooled-${item}.json
      deps:
        - models/pooled/${item}/model.ckpt
        - ${package.room}
        - models/transfer/${simulate.behaviour}
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/export/__init__.py
        - src/gazemimic/export/onnx_model.py
        - src/gazemimic/export/pointer_graph.py
        - src/gazemimic/export/pooled.py
        - src/gazemimic/export/retarget.py
        - src/gazemimic/export/stage.py
        - src/gazemimic/models
        - src/gazemimic/runtime/__init__.py
        - src/gazemimic/runtime/card.py
        - src/gazemimic/runtime/onnx_session.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/pooled_export.py
        - src/gazemimic/tracking.py
        - src/gazemimic/training/__init__.py
        - src/gazemimic/training/splits.py
      params:
        - studies
        - labels
      outs:
        - models/pooled/${item}/model.onnx
        - models/pooled/${item}/model.json
        - models/pooled/${item}/parity.json
        - models/exports/pooled-${item}.json
      metrics:
        - models/pooled/${item}/metrics.json

  # the table of every direction (one stage while transfer.models is [pointer], none when it is [])
  transfer-report:
    foreach: ${transfer.models}
    do:
      cmd: gazemimic transfer-report --dir models/transfer --report reports/transfer.md --metrics models/transfer.json
      deps:
        - models/transfer
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/evaluation/__init__.py
        - src/gazemimic/evaluation/baselines.py
        - src/gazemimic/evaluation/metrics.py
        - src/gazemimic/evaluation/transfer.py
        - src/gazemimic/export/__init__.py
        - src/gazemimic/export/onnx_model.py
        - src/gazemimic/export/pointer_graph.py
        - src/gazemimic/export/retarget.py
        - src/gazemimic/export/stage.py
        - src/gazemimic/models
        - src/gazemimic/runtime/__init__.py
        - src/gazemimic/runtime/card.py
        - src/gazemimic/runtime/onnx_session.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/transfer_report.py
        - src/gazemimic/tracking.py
        - src/gazemimic/training/__init__.py
        - src/gazemimic/training/splits.py
      params:
        - studies
        - simulate.behaviour
        - robustness.behaviours
      outs:
        - reports/transfer.md
      metrics:
        - models/transfer.json

  # the models again on a study simulated under another account of attention (robustness.behaviours:
  # race), with its own seed (robustness.seed): the main study's own commands, one stage each, under
  # data/robustness/<scenario>-<behaviour>/, then the time_block folds of robustness.models with the
  # train stage's settings, in-process (no MLflow runs, no final fit)
  robustness-simulate:
    matrix:
      scenario: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic simulate --scenario ${data.scenarios_dir}/${item.scenario}.yaml --behaviour ${item.behaviour}
      --study robustness --out data/robustness/${item.scenario}-${item.behaviour}/raw
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/portable.py
      - src/gazemimic/data/race.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/simulate.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/simulate.py
      - src/gazemimic/tracking.py
    params:
      - simulate.participants
      - simulate.damaged_files
      - robustness.seed
      - robustness.participants
    outs:
      - data/robustness/${item.scenario}-${item.behaviour}/raw

  robustness-ingest:
    matrix:
      scenario: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic ingest --input data/robustness/${item.scenario}-${item.behaviour}/raw
      --output data/robustness/${item.scenario}-${item.behaviour}/interim
    deps:
      - data/robustness/${item.scenario}-${item.behaviour}/raw
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/ingest
      - src/gazemimic/errors.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/ingest.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/tracking.py
    params:
      - ingest
    outs:
      - data/robustness/${item.scenario}-${item.behaviour}/interim

  robustness-frames:
    matrix:
      scenario: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic frames --scenario ${data.scenarios_dir}/${item.scenario}.yaml
      --samples data/robustness/${item.scenario}-${item.behaviour}/interim/samples.parquet
      --output data/robustness/${item.scenario}-${item.behaviour}/processed
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - data/robustness/${item.scenario}-${item.behaviour}/interim/samples.parquet
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/frames.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/tracking.py
    params:
      - frames
      - windows.length
      - labels
    outs:
      - data/robustness/${item.scenario}-${item.behaviour}/processed/frames.parquet
    metrics:
      - data/robustness/${item.scenario}-${item.behaviour}/processed/summary.json
    plots:
      - data/robustness/${item.scenario}-${item.behaviour}/processed/yaw_mean_sd.png
      - data/robustness/${item.scenario}-${item.behaviour}/processed/class_distribution.png

  robustness-augment:
    matrix:
      scenario: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic augment --scenario ${data.scenarios_dir}/${item.scenario}.yaml
      --frames data/robustness/${item.scenario}-${item.behaviour}/processed/frames.parquet
      --output data/robustness/${item.scenario}-${item.behaviour}/augment
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - data/robustness/${item.scenario}-${item.behaviour}/processed/frames.parquet
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/augment.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/augment.py
    params:
      - windows
      - augment
      - labels
    outs:
      - data/robustness/${item.scenario}-${item.behaviour}/augment/augmented.npz
    metrics:
      - data/robustness/${item.scenario}-${item.behaviour}/augment/augment_counts.json
    plots:
      - data/robustness/${item.scenario}-${item.behaviour}/augment/augment_classes.png

  robustness:
    matrix:
      scenario: ${scenarios}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic robustness --scenario ${data.scenarios_dir}/${item.scenario}.yaml --behaviour ${item.behaviour}
      --data data/robustness/${item.scenario}-${item.behaviour} --out models/robustness/${item.scenario}-${item.behaviour}
    deps:
      - ${data.scenarios_dir}/${item.scenario}.yaml
      - data/robustness/${item.scenario}-${item.behaviour}/processed/frames.parquet
      - data/robustness/${item.scenario}-${item.behaviour}/processed/summary.json
      - data/robustness/${item.scenario}-${item.behaviour}/augment/augmented.npz
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/portable.py
      - src/gazemimic/data/race.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/simulate.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/evaluate.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/report.py
      - src/gazemimic/evaluation/robustness.py
      - src/gazemimic/models/__init__.py
      - src/gazemimic/models/checkpoint.py
      - src/gazemimic/models/lstm.py
      - src/gazemimic/models/memory.py
      - src/gazemimic/models/pointer.py
      - src/gazemimic/models/transformer.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/robustness.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/augment.py
      - src/gazemimic/training/datamodule.py
      - src/gazemimic/training/fit.py
      - src/gazemimic/training/fits.py
      - src/gazemimic/training/module.py
      - src/gazemimic/training/splits.py
      - src/gazemimic/training/train.py
    params:
      - simulate.participants
      - robustness.seed
      - robustness.participants
      - robustness.seeds
      - robustness.models
      - windows
      - cv
      - train
      - labels
    outs:
      - models/robustness/${item.scenario}-${item.behaviour}

  # the transfer and pooled fits again on the robustness studies (another behaviour model), so that the
  # conclusions of reports/transfer.md are shown under both
  robustness-transfer-fit:
    matrix:
      model: ${transfer.models}
      room: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic pool --rooms ${item.room} --behaviour ${item.behaviour}
      --out models/transfer/fits/${item.behaviour}/${item.room}
    deps:
      - ${data.scenarios_dir}/${item.room}.yaml
      - data/robustness/${item.room}-${item.behaviour}/processed/frames.parquet
      - data/robustness/${item.room}-${item.behaviour}/augment/augmented.npz
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/pool.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/pool.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training
    params:
      - data.scenarios_dir
      - augment
      - simulate.behaviour
      - windows
      - cv
      - train
      - mlflow
      - labels
    outs:
      - models/transfer/fits/${item.behaviour}/${item.room}

  robustness-transfer:
    matrix:
      model: ${transfer.models}
      from: ${studies}
      to: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic transfer --model models/transfer/fits/${item.behaviour}/${item.from}/model.ckpt
      --scenario ${data.scenarios_dir}/${item.to}.yaml
      --frames data/robustness/${item.to}-${item.behaviour}/processed/frames.parquet
      --behaviour ${item.behaviour} --out models/transfer/${item.behaviour}/${item.from}-${item.to}
    deps:
      - models/transfer/fits/${item.behaviour}/${item.from}/model.ckpt
      - ${data.scenarios_dir}/${item.to}.yaml
      - data/robustness/${item.to}-${item.behaviour}/processed/frames.parquet
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/transfer.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training/__init__.py
      - src/gazemimic/training/splits.py
    params:
      - windows
      - labels
    outs:
      - models/transfer/${item.behaviour}/${item.from}-${item.to}

  robustness-pooled:
    matrix:
      model: ${transfer.models}
      room: ${studies}
      behaviour: ${robustness.behaviours}
    cmd: >-
      gazemimic pool --leave-out ${item.room} --behaviour ${item.behaviour}
      --out models/transfer/${item.behaviour}/pooled-${item.room}
    deps:
      - ${data.scenarios_dir}
      - data/robustness
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/angles.py
      - src/gazemimic/data/frames.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/evaluation/__init__.py
      - src/gazemimic/evaluation/baselines.py
      - src/gazemimic/evaluation/metrics.py
      - src/gazemimic/evaluation/pool.py
      - src/gazemimic/evaluation/transfer.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/onnx_model.py
      - src/gazemimic/export/pointer_graph.py
      - src/gazemimic/export/retarget.py
      - src/gazemimic/export/stage.py
      - src/gazemimic/models
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/pool.py
      - src/gazemimic/tracking.py
      - src/gazemimic/training
    params:
      - data.scenarios_dir
      - augment
      - studies
      - simulate.behaviour
      - windows
      - cv
      - train
      - mlflow
      - labels
    outs:
      - models/transfer/${item.behaviour}/pooled-${item.room}

  # per scenario, the salience scores of the main pipeline (the evaluate stages' handoffs) beside the
  # robustness studies' (one stage while robustness.behaviours is [race], none when it is [])
  robustness-report:
    foreach: ${robustness.behaviours}
    do:
      cmd: >-
        gazemimic robustness-report --dir models/robustness --scores reports/scores
        --report reports/robustness.md --metrics models/robustness.json
      deps:
        - models/robustness
        - reports/scores
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/angles.py
        - src/gazemimic/data/frames.py
        - src/gazemimic/data/portable.py
        - src/gazemimic/data/race.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/simulate.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/evaluation/__init__.py
        - src/gazemimic/evaluation/baselines.py
        - src/gazemimic/evaluation/evaluate.py
        - src/gazemimic/evaluation/metrics.py
        - src/gazemimic/evaluation/report.py
        - src/gazemimic/evaluation/robustness.py
        - src/gazemimic/models/__init__.py
        - src/gazemimic/models/checkpoint.py
        - src/gazemimic/models/lstm.py
        - src/gazemimic/models/memory.py
        - src/gazemimic/models/pointer.py
        - src/gazemimic/models/transformer.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/robustness_report.py
        - src/gazemimic/tracking.py
        - src/gazemimic/training/__init__.py
        - src/gazemimic/training/augment.py
        - src/gazemimic/training/datamodule.py
        - src/gazemimic/training/fit.py
        - src/gazemimic/training/fits.py
        - src/gazemimic/training/module.py
        - src/gazemimic/training/splits.py
        - src/gazemimic/training/train.py
      params:
        - scenarios
        - robustness
        - cv.seeds
      outs:
        - reports/robustness.md
      metrics:
        - models/robustness.json

  # every exported model of params (through the export stages' manifests, each checked against its
  # files) as a version of gazemimic-<scenario>; champion/challenger moved on registry.promote_metric
  # (in a `dvc exp run`, challenger at most: `gazemimic register --promote` moves the champion).
  # The registry is outside DVC's view (MLFLOW_TRACKING_URI is no dep), so the stage always runs; with
  # --skip-unchanged it asks nothing of MLflow and leaves registry.json (kept: persist) byte for byte
  # as it was while that records these exports in this store, so `package` reruns only on a change.
  register:
    cmd: gazemimic register --models models --manifests models/exports --skip-unchanged
    always_changed: true
    deps:
      - models/exports
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/promote.py
      - src/gazemimic/export/register.py
      - src/gazemimic/export/registry.py
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/register.py
      - src/gazemimic/tracking.py
    params:
      - scenarios
      - models
      - transfer.models
      - registry
      - mlflow.experiment_prefix
    outs:
      - models/registry.json:
          persist: true

  package:
    cmd: gazemimic package --out models/image
    deps:
      - Dockerfile
      - .dockerignore
      - pyproject.toml
      - constraints.txt
      - src/gazemimic/__init__.py
      - src/gazemimic/artifacts.py
      - src/gazemimic/cli.py
      - src/gazemimic/config.py
      - src/gazemimic/data/__init__.py
      - src/gazemimic/data/scenario.py
      - src/gazemimic/data/scene.py
      - src/gazemimic/data/timeline.py
      - src/gazemimic/errors.py
      - src/gazemimic/export/__init__.py
      - src/gazemimic/export/pull.py
      - src/gazemimic/export/registry.py
      - src/gazemimic/imports.py
      - src/gazemimic/packaging
      - src/gazemimic/py.typed
      - src/gazemimic/runtime/__init__.py
      - src/gazemimic/runtime/app.py
      - src/gazemimic/runtime/card.py
      - src/gazemimic/runtime/clock.py
      - src/gazemimic/runtime/endpoints.py
      - src/gazemimic/runtime/features.py
      - src/gazemimic/runtime/health.py
      - src/gazemimic/runtime/loop.py
      - src/gazemimic/runtime/messages.py
      - src/gazemimic/runtime/onnx_session.py
      - src/gazemimic/runtime/people.py
      - src/gazemimic/runtime/perception.py
      - src/gazemimic/runtime/perception_frame.py
      - src/gazemimic/runtime/robots.py
      - src/gazemimic/runtime/ros2
      - src/gazemimic/runtime/rules.py
      - src/gazemimic/runtime/smoothing.py
      - src/gazemimic/runtime/sources.py
      - src/gazemimic/stages/__init__.py
      - src/gazemimic/stages/options.py
      - src/gazemimic/stages/package.py
      - src/gazemimic/stages/robot.py
      - src/gazemimic/tracking.py
      - models/registry.json
    params:
      - package
    outs:
      - models/image/${package.scenario}.oci.tar
    metrics:
      - models/image/image.json

  # the same image with more extras (params.yaml package.variants: [ros2] = the ROS 2 image too), built
  # beside the default one into its own folder; no stage while `variants` is []
  package-variant:
    foreach: ${package.variants}
    do:
      cmd: gazemimic package --extras runtime,${item} --out models/image-${item}
      deps:
        - Dockerfile
        - .dockerignore
        - pyproject.toml
        - constraints.txt
        - src/gazemimic/__init__.py
        - src/gazemimic/artifacts.py
        - src/gazemimic/cli.py
        - src/gazemimic/config.py
        - src/gazemimic/data/__init__.py
        - src/gazemimic/data/scenario.py
        - src/gazemimic/data/scene.py
        - src/gazemimic/data/timeline.py
        - src/gazemimic/errors.py
        - src/gazemimic/export/__init__.py
        - src/gazemimic/export/pull.py
        - src/gazemimic/export/registry.py
        - src/gazemimic/imports.py
        - src/gazemimic/packaging
        - src/gazemimic/py.typed
        - src/gazemimic/runtime/__init__.py
        - src/gazemimic/runtime/app.py
        - src/gazemimic/runtime/card.py
        - src/gazemimic/runtime/clock.py
        - src/gazemimic/runtime/endpoints.py
        - src/gazemimic/runtime/features.py
        - src/gazemimic/runtime/health.py
        - src/gazemimic/runtime/loop.py
        - src/gazemimic/runtime/messages.py
        - src/gazemimic/runtime/onnx_session.py
        - src/gazemimic/runtime/people.py
        - src/gazemimic/runtime/perception.py
        - src/gazemimic/runtime/perception_frame.py
        - src/gazemimic/runtime/robots.py
        - src/gazemimic/runtime/ros2
        - src/gazemimic/runtime/rules.py
        - src/gazemimic/runtime/smoothing.py
        - src/gazemimic/runtime/sources.py
        - src/gazemimic/stages/__init__.py
        - src/gazemimic/stages/options.py
        - src/gazemimic/stages/package.py
        - src/gazemimic/stages/robot.py
        - src/gazemimic/tracking.py
        - models/registry.json
      params:
        - package
      outs:
        - models/image-${item}/${package.scenario}-${item}.oci.tar
      metrics:
        - models/image-${item}/image.json
