# The gazemimic robot runtime: `gazemimic robot` with one exported model (model.onnx + its model.json
# card) and nothing of the training stack (no torch, Lightning, MLflow, pandas): numpy, onnxruntime,
# qi, pyyaml and pydantic only (the base dependencies + the `runtime` extra).
#
# `gazemimic package` builds it (docker, podman or buildah; see src/gazemimic/packaging/). By hand,
# from the repository root (the .dockerignore lets only what is needed into the context):
#
#   docker build --build-arg MODEL_DIR=models/scenario2/lstm -t gazemimic-runtime .
#
# Behind an HTTPS-intercepting proxy, give pip the host's CA bundle (and, if needed, its settings) as
# build secrets; they are mounted for the one RUN that calls pip and never land in a layer:
#
#   docker build --secret id=ca_bundle,src=/etc/ssl/certs/ca-certificates.crt \
#                --secret id=pip_conf,src=/path/to/pip.conf ...
#
# Run (the defaults come from the environment variables below; flags after the image name win):
#
#   docker run --rm -e NAO_URL=nao://192.168.1.12:9559 -p 5005:5005/udp IMAGE
#   docker run --rm --network none IMAGE --perception replay: --duration 5     # the card's own scenario
#
# The ROS 2 variant (--perception ros2: / --robot ros2:, Cyclone DDS; docs/ros2.md) adds the ros2 extra;
# `gazemimic package --out build/image-ros2 --extras runtime,ros2` builds it as
# gazemimic-runtime:<version>-<scenario>-ros2 (the default image's tag and archive stay as they are). By hand:
#
#   docker build --build-arg MODEL_DIR=models/scenario2/lstm --build-arg EXTRAS=runtime,ros2 -t gazemimic-runtime:0.1.0-scenario2-ros2 .
#   docker run --rm --network host -e ROS_DOMAIN_ID=0 IMAGE --perception ros2: --robot ros2:

ARG BASE_IMAGE=python:3.11-slim

# --- build: the gazemimic wheel and a venv with its runtime dependencies ---------------------------
FROM ${BASE_IMAGE} AS build
# marks this stage's images, so that `gazemimic package` can prune them once the runtime image is saved
LABEL io.gazemimic.build-stage="true"
ARG MODEL_DIR=model
ARG MODEL_SHA256=
# the extras installed: ".[runtime]" (libqi, onnxruntime); EXTRAS=runtime,ros2 (".[runtime,ros2]") adds Cyclone DDS
ARG EXTRAS=runtime
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_DEFAULT_TIMEOUT=120
WORKDIR /src
COPY pyproject.toml README.md constraints.txt ./
COPY src/ src/
# ca_bundle: a PEM bundle pip trusts instead of its own (the host's, with any intercepting proxy's CA);
# pip_conf: a pip.conf with the host's index settings (index-url, extra-index-url, trusted-host,
# proxy, timeout). Both optional; empty files mean "none".
RUN --mount=type=secret,id=ca_bundle --mount=type=secret,id=pip_conf \
    set -eu; \
    if [ -s /run/secrets/pip_conf ]; then export PIP_CONFIG_FILE=/run/secrets/pip_conf; fi; \
    if [ -s /run/secrets/ca_bundle ]; then export PIP_CERT=/run/secrets/ca_bundle; fi; \
    python3 -m venv /opt/venv; \
    /opt/venv/bin/pip wheel --quiet --no-deps --wheel-dir /wheels .; \
    wheel="$(ls /wheels/gazemimic-*.whl)"; \
    /opt/venv/bin/pip install --quiet --constraint constraints.txt "${wheel}[${EXTRAS}]"; \
    /opt/venv/bin/pip uninstall --quiet --yes pip setuptools wheel 2>/dev/null || true; \
    find /opt/venv -depth -type d -name tests -path '*/site-packages/numpy/*' -exec rm -rf {} +
COPY ${MODEL_DIR}/model.onnx ${MODEL_DIR}/model.json /opt/gazemimic/model/
# The model is checked here, once: its sha256 against its card (and against MODEL_SHA256, the image
# label, when given), onnxruntime loads it, and the card's scenario is written out for `replay:`.
RUN set -eu; \
    cd /opt/gazemimic/model; \
    if [ -n "${MODEL_SHA256}" ]; then echo "${MODEL_SHA256}  model.onnx" | sha256sum -c -; fi; \
    /opt/venv/bin/python -c "import sys, yaml, onnxruntime; \
from pathlib import Path; \
from gazemimic.runtime.card import verified_card; \
from gazemimic.runtime.app import card_scenario; \
card = verified_card(Path('model.onnx')); card_scenario(card); \
onnxruntime.InferenceSession('model.onnx', providers=['CPUExecutionProvider']); \
Path('scenario.yaml').write_text(yaml.safe_dump(card.scenario_spec, sort_keys=False), encoding='utf-8'); \
print(f'model {card.scenario}/{card.model} sha256 {card.onnx_sha256[:12]} ok')"; \
    chmod -R a+rX /opt/gazemimic /opt/venv

# --- runtime -------------------------------------------------------------------------------------
FROM ${BASE_IMAGE}
ARG BASE_IMAGE
ARG VERSION=
ARG SCENARIO=
ARG MODEL_NAME=
ARG MODEL_SHA256=
ARG GIT_COMMIT=
ARG EXTRAS=runtime
LABEL org.opencontainers.image.title="gazemimic-runtime" \
      org.opencontainers.image.description="gazemimic robot: perception -> ONNX gaze model -> NAO head yaw" \
      org.opencontainers.image.licenses="MIT" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${GIT_COMMIT}" \
      org.opencontainers.image.base.name="${BASE_IMAGE}" \
      io.gazemimic.scenario="${SCENARIO}" \
      io.gazemimic.model="${MODEL_NAME}" \
      io.gazemimic.model.sha256="${MODEL_SHA256}" \
      io.gazemimic.extras="${EXTRAS}" \
      io.gazemimic.healthcheck="python -m gazemimic.runtime.health /tmp/gazemimic/status.json"
# A fixed non-root user, written directly so that it needs no useradd in the base.
# /var/log/gazemimic is its own, so that a named volume mounted there (docs/deploy/) is writable by it.
RUN set -eu; \
    echo 'gazemimic:x:10001:10001:gazemimic runtime:/home/gazemimic:/usr/sbin/nologin' >> /etc/passwd; \
    echo 'gazemimic:x:10001:' >> /etc/group; \
    mkdir -p /home/gazemimic /tmp/gazemimic /var/log/gazemimic; \
    chown 10001:10001 /home/gazemimic /tmp/gazemimic /var/log/gazemimic
COPY --from=build /opt/venv /opt/venv
COPY --from=build /opt/gazemimic /opt/gazemimic
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MODEL=/opt/gazemimic/model/model.onnx \
    PERCEPTION=udp://0.0.0.0:5005 \
    BIND=0.0.0.0 \
    NAO_URL=sim \
    STATUS_FILE=/tmp/gazemimic/status.json
USER 10001:10001
WORKDIR /home/gazemimic
EXPOSE 5005/udp
# Healthy while the loop has written a step within 3 s (gazemimic.runtime.health, standard library only).
# The OCI image config has no HEALTHCHECK field, so the OCI archive loses it: the label above carries
# the command for `--health-cmd` after `podman load` / `docker load` of the archive.
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD python -m gazemimic.runtime.health "$STATUS_FILE"
ENTRYPOINT ["gazemimic", "robot"]
