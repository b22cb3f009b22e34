# gazemimic on the robot PC for months, with podman compose or docker compose: the same container, with
# the same options, as docs/deploy/gazemimic.container (tests/packaging/test_deploy.py holds them to each
# other). The image: podman load -i models/image/scenario2.oci.tar, then tag image.json's "tag" as
# localhost/gazemimic-runtime:current (or set GAZEMIMIC_IMAGE to it).
#
#   GAZEMIMIC_IMAGE=<image.json's tag> podman compose -f docs/deploy/compose.yaml up -d
#
# Set PERCEPTION and NAO_URL to the lab's (README: "The robot").
services:
  gazemimic:
    image: ${GAZEMIMIC_IMAGE:-localhost/gazemimic-runtime:current}
    container_name: gazemimic
    # the host's network: DDS discovery (ROS 2) and the Kinect bridge's UDP datagrams reach the container
    network_mode: host
    # a failed run (a NAO never reached, a model that does not load) is started again; its log is kept as
    # run.jsonl.1
    restart: on-failure
    environment:
      PERCEPTION: udp://0.0.0.0:5005
      BIND: 0.0.0.0
      NAO_URL: nao://nao.local:9559
      LOG_FILE: /var/log/gazemimic/run.jsonl
      LOG_MAX_MB: "256"
    volumes:
      - gazemimic-logs:/var/log/gazemimic
    healthcheck:
      test: ["CMD-SHELL", "python -m gazemimic.runtime.health /tmp/gazemimic/status.json"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s
    # SIGTERM: the head returns ahead and its stiffness is released before the container exits
    stop_grace_period: 30s

volumes:
  gazemimic-logs:
