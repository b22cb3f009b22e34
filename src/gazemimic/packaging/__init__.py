"""The robot runtime as a container image (`gazemimic package`, `gazemimic base-image`).

- `builders`: which image builder works on this machine (docker with a daemon that answers, else
  podman, else buildah) and the exact commands for it; the commands are built by pure functions.
- `base_image`: the base the Dockerfile builds on: `python:3.11-slim` when its registry answers, else
  a local Debian bookworm base made with debootstrap (offline apart from the Debian mirror).
- `stage`: the DVC `package` stage: pick the model (the registry's champion or an explicit one),
  build, save an OCI archive and write image.json.

Standard library only (plus gazemimic's own runtime card); nothing here imports the training stack,
except that fetching a champion that is not on disk goes through MLflow (`gazemimic pull-model`).
"""
