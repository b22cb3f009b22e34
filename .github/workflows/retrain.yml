# Retraining for a lab's fork: new data (a data/*.dvc file), new params or new code -> dvc repro on a
# CI runner, results pushed to the DVC remote, models registered in MLflow, metrics and plots against
# main in the job summary. A tag (v*) also builds and pushes the robot runtime image.
#
# Secrets (Settings -> Secrets and variables -> Actions):
#   DVC_REMOTE_URL         the DVC remote, e.g. s3://lab-bucket/gazemimic (credentials below as needed)
#   AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, GOOGLE_APPLICATION_CREDENTIALS_JSON ...: the remote's own
#   MLFLOW_TRACKING_URI    the lab's MLflow server, e.g. https://mlflow.lab.example (plus MLFLOW_TRACKING_USERNAME
#                          and MLFLOW_TRACKING_PASSWORD when it asks for them)
#
# The steps are scripts/ci-retrain.sh's, so that they run the same on a lab machine.
name: retrain

on:
  push:
    branches: [main]
    # Path filters are not evaluated for tag pushes: every v* tag runs (the image job).
    tags: ["v*"]
    paths:
      - "data/**.dvc"
      - params.yaml
      - dvc.yaml
      - "src/**"
  workflow_dispatch:
    inputs:
      force:
        description: "dvc repro --force (rerun every stage)"
        type: boolean
        default: false

concurrency:
  group: retrain-${{ github.ref }}
  cancel-in-progress: false

permissions:
  contents: read

env:
  PYTHONUNBUFFERED: "1"
  # CPU wheels of torch (the runners have no GPU); the versions stay those of constraints.txt
  PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu
  DVC_REMOTE_URL: ${{ secrets.DVC_REMOTE_URL }}
  MLFLOW_TRACKING_URI: ${{ secrets.MLFLOW_TRACKING_URI }}
  MLFLOW_TRACKING_USERNAME: ${{ secrets.MLFLOW_TRACKING_USERNAME }}
  MLFLOW_TRACKING_PASSWORD: ${{ secrets.MLFLOW_TRACKING_PASSWORD }}
  AWS_ACCESS_KEY_ID: ${{ secrets.AWS_ACCESS_KEY_ID }}
  AWS_SECRET_ACCESS_KEY: ${{ secrets.AWS_SECRET_ACCESS_KEY }}

jobs:
  retrain:
    if: github.ref_type == 'branch'
    runs-on: ubuntu-24.04
    timeout-minutes: 180
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0  # dvc metrics/plots diff against main need its history

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: |
            pyproject.toml
            constraints.txt

      - name: Virtual environment (make venv)
        run: |
          make venv
          echo "$GITHUB_WORKSPACE/.venv/bin" >> "$GITHUB_PATH"

      - name: DVC remote from the DVC_REMOTE_URL secret
        run: scripts/ci-retrain.sh remote

      - name: dvc pull
        run: scripts/ci-retrain.sh pull

      - name: dvc repro
        run: scripts/ci-retrain.sh repro
        env:
          DVC_REPRO_ARGS: ${{ inputs.force && '--force' || '' }}

      - name: dvc push
        run: scripts/ci-retrain.sh push

      - name: Register in MLflow
        run: scripts/ci-retrain.sh register

      - name: Metrics and plots against main (job summary)
        if: always()
        run: scripts/ci-retrain.sh report
        env:
          BASELINE_REF: origin/${{ github.event.repository.default_branch }}

      - name: Upload reports
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: reports-${{ github.run_id }}
          path: |
            reports/
            models/registry.json
          if-no-files-found: warn

  image:
    if: startsWith(github.ref, 'refs/tags/v')
    runs-on: ubuntu-24.04
    timeout-minutes: 60
    permissions:
      contents: read
      packages: write
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Virtual environment (make venv)
        run: |
          make venv
          echo "$GITHUB_WORKSPACE/.venv/bin" >> "$GITHUB_PATH"

      - name: Exported models from the DVC remote
        run: |
          scripts/ci-retrain.sh remote
          dvc pull --allow-missing

      - name: gazemimic package (docker; the registry's champion of params package.scenario)
        run: gazemimic package --out models/image

      - uses: docker/login-action@v3
        with:
          registry: ghcr.io
          username: ${{ github.actor }}
          password: ${{ secrets.GITHUB_TOKEN }}

      - name: Push to ghcr.io
        run: |
          tag="$(python -c 'import json; print(json.load(open("models/image/image.json"))["tag"])')"
          owner="$(echo "${{ github.repository_owner }}" | tr '[:upper:]' '[:lower:]')"
          remote="ghcr.io/${owner}/${tag}"
          docker tag "$tag" "$remote"
          docker push "$remote"
          echo "pushed \`$remote\`" >> "$GITHUB_STEP_SUMMARY"

      - uses: actions/upload-artifact@v4
        with:
          name: image-${{ github.ref_name }}
          path: models/image/image.json
