# Retraining for a lab's fork: new data (a data/*.dvc file), new params or new code -> dvc repro on a
# CI runner, results pushed to the DVC remote, models registered in MLflow, and the new dvc.lock
# committed on a branch retrain/<UTC time>-<sha> (parent: the commit that was retrained) with a pull
# request whose body is the metrics and params diff; metrics and plots against main in the job summary.
# A tag (v*) also builds and pushes the robot runtime image.
#
# The trace in git: the outputs pushed to the DVC remote are named by the branch's dvc.lock, so they are
# reachable from a commit. The image job runs on the tagged commit and pulls what *its* dvc.lock names
# (scripts/ci-retrain.sh release), so tag the retrain pull request's merge commit (or a later one); a tag
# on a commit whose lock is not what its code and params produce (the retraining not merged yet) fails
# there instead of packaging the models of an older lock.
#
# The pull request is opened with the built-in GITHUB_TOKEN: allow it in Settings -> Actions -> General
# -> "Allow GitHub Actions to create and approve pull requests". Pull requests and pushes made with that
# token start no workflows, so test.yml does not run on them by itself; a RETRAIN_PR_TOKEN secret (a
# fine-grained token with pull-requests: write) opens the pull request instead, and then it does.
#
# Secrets (Settings -> Secrets and variables -> Actions):
#   DVC_REMOTE_URL         the DVC remote, e.g. s3://lab-bucket/gazemimic (credentials below as needed)
#   AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, GOOGLE_APPLICATION_CREDENTIALS_JSON ...: the remote's own
#   MLFLOW_TRACKING_URI    the lab's MLflow server, e.g. https://mlflow.lab.example (plus MLFLOW_TRACKING_USERNAME
#                          and MLFLOW_TRACKING_PASSWORD when it asks for them)
#   RETRAIN_PR_TOKEN       optional, see above
#
# Actions are pinned by commit SHA (the tag in the comment); update both together.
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
    permissions:
      contents: write       # push the retrain/* branch with the new dvc.lock
      pull-requests: write  # open its pull request
    steps:
      - uses: actions/checkout@11bd71901bbe5b1630ceea73d27597364c9af683 # v4.2.2
        with:
          fetch-depth: 0  # dvc metrics/plots diff against main need its history
          # persist-credentials stays true: the branch step pushes with this job's token

      - uses: actions/setup-python@a26af69be951a213d495a4c3e4e4022e16d87065 # v5.6.0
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

      # only after push: the branch's dvc.lock names outputs the DVC remote has (the step checks)
      # (the pull request's body goes to reports/retrain-pr.md, in the reports artifact too)
      - name: Commit the new dvc.lock on a retrain/* branch and push it
        id: branch
        run: scripts/ci-retrain.sh branch
        env:
          RETRAIN_BASE_BRANCH: ${{ github.ref_name }}

      - name: Pull request of the branch, the metrics diff as its body
        if: steps.branch.outputs.pushed == 'true'
        run: scripts/ci-retrain.sh pr
        env:
          GH_TOKEN: ${{ secrets.RETRAIN_PR_TOKEN || secrets.GITHUB_TOKEN }}

      - name: Metrics and plots against main (job summary)
        if: always()
        run: scripts/ci-retrain.sh report
        env:
          BASELINE_REF: origin/${{ github.event.repository.default_branch }}

      - name: Upload reports
        if: always()
        uses: actions/upload-artifact@ea165f8d65b6e75b540449e92b4886f43607fa02 # v4.6.2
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
      # the tagged commit: its dvc.lock is the one of the last merged retrain pull request
      - uses: actions/checkout@11bd71901bbe5b1630ceea73d27597364c9af683 # v4.2.2

      - uses: actions/setup-python@a26af69be951a213d495a4c3e4e4022e16d87065 # v5.6.0
        with:
          python-version: "3.11"

      - name: Virtual environment (make venv)
        run: |
          make venv
          echo "$GITHUB_WORKSPACE/.venv/bin" >> "$GITHUB_PATH"

      # what this commit's dvc.lock names, nothing missing, and that lock up to date with the code and
      # params of this commit (else: the retraining of them is not merged yet)
      - name: Exported models from the DVC remote (the tagged commit's dvc.lock)
        run: scripts/ci-retrain.sh remote release
        env:
          DVC_RELEASE_TARGETS: register

      - name: gazemimic package (docker; the registry's champion of params package.scenario)
        run: gazemimic package --out models/image

      - uses: docker/login-action@74a5d142397b4f367a81961eba4e8cd7edddf772 # v3.4.0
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

      - uses: actions/upload-artifact@ea165f8d65b6e75b540449e92b4886f43607fa02 # v4.6.2
        with:
          name: image-${{ github.ref_name }}
          path: models/image/image.json
