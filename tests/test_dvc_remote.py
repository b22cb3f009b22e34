"""A real DVC remote, added the way the README says: `dvc remote add` an s3:// remote (an S3-compatible
moto server on loopback), `dvc push`, a second clone, `dvc pull`, and nothing to reproduce there."""

from __future__ import annotations

import hashlib
import random
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
BUCKET = "gazemimic-dvc-test"
KEY_ID, SECRET = "testing-key-id", "testing-secret"

SPLIT = """\
import sys
from pathlib import Path

data = Path(sys.argv[1]).read_bytes()
out = Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
for i in range(0, len(data), 4096):
    (out / f"part-{i // 4096:03d}.bin").write_bytes(data[i:i + 4096])
"""

DIGEST = """\
import hashlib
import json
import sys
from pathlib import Path

parts = sorted(Path(sys.argv[1]).iterdir())
digest = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in parts}
Path(sys.argv[2]).write_text(json.dumps(digest, indent=1, sort_keys=True))
"""

DVC_YAML = """\
stages:
  split:
    cmd: python split.py data/raw.bin out/parts
    deps: [split.py, data/raw.bin]
    outs: [out/parts]
  digest:
    cmd: python digest.py out/parts out/digest.json
    deps: [digest.py, out/parts]
    outs: [out/digest.json]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def isolated_env(tmp_path, venv_env) -> dict[str, str]:
    """The CLI user's environment: this venv's `dvc` and `python` first, a git identity, dummy AWS
    credentials, and no AWS, DVC or git configuration of the machine read."""
    home = tmp_path / "home"
    home.mkdir()
    (home / "aws_config").write_text("[default]\nregion = us-east-1\n")
    (home / "aws_credentials").write_text("")
    (home / "gitconfig").write_text("[init]\n\tdefaultBranch = main\n")
    env = {k: v for k, v in venv_env.items() if not k.startswith(("AWS_", "DVC_", "GIT_"))}
    env.update(
        {
            "AWS_ACCESS_KEY_ID": KEY_ID,
            "AWS_SECRET_ACCESS_KEY": SECRET,
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_CONFIG_FILE": str(home / "aws_config"),
            "AWS_SHARED_CREDENTIALS_FILE": str(home / "aws_credentials"),
            "AWS_EC2_METADATA_DISABLED": "true",
            "DVC_NO_ANALYTICS": "1",
            "DVC_GLOBAL_CONFIG_DIR": str(home / "dvc_global"),
            "DVC_SYSTEM_CONFIG_DIR": str(home / "dvc_system"),
            "DVC_SITE_CACHE_DIR": str(home / "dvc_site"),
            "GIT_CONFIG_NOSYSTEM": "1",
            "GIT_CONFIG_GLOBAL": str(home / "gitconfig"),
            "GIT_AUTHOR_NAME": "Gaze Tester",
            "GIT_AUTHOR_EMAIL": "tester@example.invalid",
            "GIT_COMMITTER_NAME": "Gaze Tester",
            "GIT_COMMITTER_EMAIL": "tester@example.invalid",
            "HOME": str(home),
        }
    )
    return env


@pytest.fixture
def s3_server(tmp_path, isolated_env):
    """`moto_server` on a free loopback port, answering S3, with one empty bucket; killed afterwards."""
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    log_path = tmp_path / "moto.log"
    log = log_path.open("wb")
    proc = subprocess.Popen(
        [str(BIN / "moto_server"), "-H", "127.0.0.1", "-p", str(port)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=isolated_env,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"{url}/moto-api/", timeout=2):
                    break
            except urllib.error.HTTPError:
                break  # it answers
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"moto_server did not start:\n{log_path.read_text()[-2000:]}")
            time.sleep(0.3)

        import boto3

        s3 = boto3.session.Session(
            aws_access_key_id=KEY_ID, aws_secret_access_key=SECRET, region_name="us-east-1"
        ).client("s3", endpoint_url=url)
        s3.create_bucket(Bucket=BUCKET)
        yield url, s3
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)
        log.close()


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout + out.stderr


def _tracked(root: Path) -> dict[str, bytes]:
    """Every file that DVC tracks in this project (the added data and both stages' outputs)."""
    files = [root / "data" / "raw.bin", root / "out" / "digest.json"]
    if (root / "out" / "parts").is_dir():
        files += sorted((root / "out" / "parts").iterdir())
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in files if p.is_file()}


def test_push_to_an_s3_remote_and_pull_into_a_fresh_clone(tmp_path, isolated_env, s3_server):
    url, s3 = s3_server
    env = isolated_env
    dvc = str(BIN / "dvc")

    origin = tmp_path / "origin"
    (origin / "data").mkdir(parents=True)
    (origin / "data" / "raw.bin").write_bytes(random.Random(13).randbytes(5 * 4096 + 123))
    (origin / "split.py").write_text(SPLIT)
    (origin / "digest.py").write_text(DIGEST)
    (origin / "dvc.yaml").write_text(DVC_YAML)
    _run(["git", "init", "-q"], origin, env)
    _run([dvc, "init", "-q"], origin, env)
    _run([dvc, "add", "data/raw.bin"], origin, env)
    first = _run([dvc, "repro"], origin, env)
    assert "Running stage 'split'" in first and "Running stage 'digest'" in first
    expected = _tracked(origin)
    assert len(expected) == 2 + 6  # raw.bin, digest.json and six parts
    _run(["git", "add", "-A"], origin, env)
    _run(["git", "commit", "-q", "-m", "tiny pipeline"], origin, env)

    # the README's steps
    _run([dvc, "remote", "add", "-d", "storage", f"s3://{BUCKET}/gazemimic"], origin, env)
    _run([dvc, "remote", "modify", "storage", "endpointurl", url], origin, env)
    _run(["git", "commit", "-q", "-am", "dvc remote"], origin, env)
    assert s3.list_objects_v2(Bucket=BUCKET).get("KeyCount", 0) == 0
    pushed = _run([dvc, "push"], origin, env)
    assert "pushed" in pushed
    keys = [o["Key"] for o in s3.list_objects_v2(Bucket=BUCKET, Prefix="gazemimic/")["Contents"]]
    # every file's content is an object (plus the .dir listing of out/parts), under DVC's md5 layout
    assert len(keys) == len(set(expected.values())) + 1
    want = {hashlib.md5(b).hexdigest() for b in expected.values()}
    got = {k.split("/")[-2] + k.split("/")[-1] for k in keys if k.startswith("gazemimic/files/md5/")}
    assert want <= got
    assert "in sync" in _run([dvc, "status", "--cloud"], origin, env)

    clone = tmp_path / "clone"
    _run(["git", "clone", "-q", str(origin), str(clone)], tmp_path, env)
    assert _tracked(clone) == {}  # git has only the .dvc file, dvc.lock and out/.gitignore
    assert not (clone / ".dvc" / "cache").exists()  # the clone can only get the data from the remote
    assert "up to date" not in _run([dvc, "status"], clone, env)

    _run([dvc, "pull"], clone, env)
    assert _tracked(clone) == expected
    assert "Data and pipelines are up to date." in _run([dvc, "status"], clone, env)
    again = _run([dvc, "repro"], clone, env)
    assert "Running stage" not in again
    assert "Stage 'split' didn't change, skipping" in again and "Stage 'digest' didn't change, skipping" in again
    assert _run(["git", "status", "--porcelain"], clone, env).strip() == ""
