# `make test`, the README's test command, on every push and pull request. The image tests build and
# run the robot runtime image with the runner's docker (base python:3.11-slim from Docker Hub).
name: test

on:
  push:
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

jobs:
  test:
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    env:
      PYTHONUNBUFFERED: "1"
      PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu
      GAZEMIMIC_IMAGE_TESTS: require
      GAZEMIMIC_TEST_BASE_IMAGE: python:3.11-slim
    steps:
      - uses: actions/checkout@11bd71901bbe5b1630ceea73d27597364c9af683 # v4.2.2

      - uses: actions/setup-python@a26af69be951a213d495a4c3e4e4022e16d87065 # v5.6.0
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: |
            pyproject.toml
            constraints.txt

      - name: make test
        run: make test PYTEST_ARGS="-q"
