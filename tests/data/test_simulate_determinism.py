"""The simulated study and the data stages write the same bytes on every CPU (issue #11 §4).

numpy runs sin, exp, power, log, arctan2, ... on float64 arrays through SIMD kernels it picks by CPU
(AVX-512 ones on one machine, AVX2 or baseline ones on another) that may differ in the last bit. Before
the fix the study's truth.parquet (unrounded head yaw with np.sin drift) differed between machines, and
so did dvc.lock's hash of data/raw/sim/<scenario>. Three checks on a tiny study (8 participants of
scenario2, damaged files included) and what ingest, frames and augment make of it:

- its files against the md5s recorded below: a machine that writes other bytes for the same seed fails,
  whatever its CPU (CI on another CPU, a lab's machine);
- the same stages in a subprocess with numpy's dispatched SIMD kernels turned off
  (NPY_DISABLE_CPU_FEATURES), i.e. numpy's baseline kernels: the same bytes;
- the same stages with numpy's transcendental functions moved by one ulp, which is what another CPU's
  kernels look like: the same bytes. This one needs no particular CPU.

Re-recording RECORDED: `PYTHONPATH=src python tests/data/test_simulate_determinism.py` prints the new
table. Only do it for an intended change: a new hash means the default study changes for every user
(dvc.lock's simulate outputs and everything downstream). A pyarrow, pandas or matplotlib upgrade in
constraints.txt may change the Parquet or PNG bytes without changing the data: compare the tables, then
re-record.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SCENARIO = "scenario2"
PARTICIPANTS = 8  # the smallest study that carries one damaged file of each kind
SEED = 7

# md5 of every file of the tiny study; re-record only as the module docstring says
RECORDED = {
    "interim/ingest_report.json": "ae8c680320a45b8adf04ad712248dc91",
    "interim/quarantine/P02.csv": "f28a66244f249c39f8dbf2d1ad0582c1",
    "interim/samples.parquet": "2e061df1cda0f9a271f54581646b1660",
    "processed/augment/augment_classes.png": "ad34c83951041c7b7c41b3af0b47cc8f",
    "processed/augment/augment_counts.json": "e3ad2c945178939af0b0f3790545810d",
    "processed/augment/augmented.npz": "aeeb69f74ebd0b65c28d19ac43fc6390",
    "processed/class_distribution.png": "2fef72defcce470e7a3f64d88646dce1",
    "processed/frames.parquet": "d571f5378d550d82056aa1633f8c0d98",
    "processed/summary.json": "c98169189ed0abd02d016756ce873e13",
    "processed/yaw_mean_sd.png": "6988c9312492e6b98a701b5292e68e3e",
    "raw/P01.csv": "89a9838cba7cccc960607ce3e5da1fb1",
    "raw/P01.json": "6db20d8381efc31f983eed649042ce47",
    "raw/P02.csv": "f28a66244f249c39f8dbf2d1ad0582c1",
    "raw/P02.json": "8723287bc6b1553dd09470f52aa9bb33",
    "raw/P03.csv": "8bd209d79ae5db4a73d5ca1578bc9382",
    "raw/P03.json": "bfe6ed260f1fed81bd74005e4336079e",
    "raw/P04.csv": "95b90465df7ab8a3363cb0de8b4f1797",
    "raw/P04.json": "2d4ff4c03d6561c7b820c15017dd1c8e",
    "raw/P05.csv": "9e296662cf19f1f6be4d5fdf97249b52",
    "raw/P05.json": "ced27366d000032ead1d21cb06cda3f3",
    "raw/P06.csv": "73286408aeab18aa8e27994f5939b16b",
    "raw/P06.json": "91ce419c9971957fa5c4196e55d7d482",
    "raw/P07.csv": "d97d0826335fd40af40c2e06517b0b5f",
    "raw/P07.json": "0b659e56d0978fd39be6dc5273f60901",
    "raw/P08.csv": "595c6c143f76b908e4cf57500a68a28d",
    "raw/P08.json": "40cb3b5c6da4136ced1b19d93221d5ca",
    "raw/study.json": "671373764cbda7843c3c392055210d6b",
    "raw/truth.parquet": "046d82c2c89d9ae343f3c25c9a8b699a",
}


def build_study(root: Path) -> Path:
    """Simulate, ingest, frames, augment as the dvc stages do (paths relative to `root`, like dvc's)."""
    from gazemimic.config import load_params
    from gazemimic.data.frames import run_frames
    from gazemimic.data.ingest import run_ingest
    from gazemimic.data.simulate import run_simulate
    from gazemimic.training.augment import run_augment

    params = load_params(REPO / "params.yaml")
    ing = params.ingest
    scenario = REPO / "data" / "scenarios" / f"{SCENARIO}.yaml"
    root.mkdir(parents=True, exist_ok=True)
    with contextlib.chdir(root):  # ingest_report.json names its input folder: the same relative one everywhere
        raw, interim, processed = Path("raw"), Path("interim"), Path("processed")
        run_simulate(scenario, raw, participants=PARTICIPANTS, seed=SEED)
        run_ingest(
            raw,
            interim,
            ing.profile(),
            max_bad_fraction=ing.max_bad_fraction,
            max_drop_fraction=ing.max_drop_fraction,
            max_file_mb=ing.max_file_mb,
        )
        run_frames(scenario, interim / "samples.parquet", processed, params)
        run_augment(scenario, processed / "frames.parquet", processed / "augment", params)
    return root


def file_hashes(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.md5(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def assert_same_files(got: dict[str, str], want: dict[str, str], what: str) -> None:
    assert sorted(got) == sorted(want), f"{what}: other files"
    differ = [name for name in want if got[name] != want[name]]
    assert not differ, f"{what}: {len(differ)} of {len(want)} files differ: {differ}"


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> dict[str, str]:
    return file_hashes(build_study(tmp_path_factory.mktemp("det") / "study"))


def test_tiny_study_has_the_recorded_bytes(study):
    # a failure lists the files whose bytes changed; see the module docstring before re-recording
    assert_same_files(study, RECORDED, "the tiny study against the md5s recorded in this test")


def _dispatch_targets() -> list[str]:
    """numpy's SIMD dispatch targets (X86_V3, X86_V4, AVX512_ICL, ...), whether this CPU has them or not."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__
    except ImportError:  # numpy < 2
        return []
    return list(__cpu_dispatch__)


def _dispatched_features() -> list[str]:
    """The dispatch targets numpy uses here: those this CPU has, less any NPY_*_CPU_FEATURES turned off."""
    from numpy._core._multiarray_umath import __cpu_features__

    return [f for f in _dispatch_targets() if __cpu_features__.get(f)]


def test_same_bytes_with_numpy_simd_kernels_off(study, tmp_path):
    features = _dispatched_features()
    if not features:
        pytest.skip(
            "numpy runs no dispatched SIMD kernels here (none for this CPU, or NPY_*_CPU_FEATURES turned them "
            "off): only its baseline ones, nothing to turn off"
        )
    import gazemimic

    env = dict(
        os.environ,
        NPY_DISABLE_CPU_FEATURES=" ".join(_dispatch_targets()),  # all of them: baseline only
        PYTHONPATH=os.pathsep.join([str(Path(gazemimic.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]),
    )
    env.pop("NPY_ENABLE_CPU_FEATURES", None)  # numpy refuses both at once
    out = subprocess.run(
        [sys.executable, __file__, "--build", str(tmp_path / "study")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    still_on = json.loads(out.stdout.strip().splitlines()[-1])
    assert not still_on, f"NPY_DISABLE_CPU_FEATURES={env['NPY_DISABLE_CPU_FEATURES']} left {still_on} on"
    assert_same_files(file_hashes(tmp_path / "study"), study, f"with numpy's {' '.join(features)} kernels off")


class _OneUlpOff:
    """A numpy ufunc whose float results are moved one ulp up wherever bit 3 of the result is set
    (about half of them): the last-bit disagreement between two CPUs' SIMD kernels."""

    def __init__(self, ufunc):
        self._ufunc = ufunc

    def __getattr__(self, name):  # .outer, .reduce, .nin, ...: the real ufunc's
        return getattr(self._ufunc, name)

    def __call__(self, *args, **kwargs):
        out = self._ufunc(*args, **kwargs)
        arr = np.asarray(out)
        if "out" in kwargs or arr.dtype not in (np.float32, np.float64):
            return out
        bits = arr.view(np.int64 if arr.dtype == np.float64 else np.int32)
        moved = np.where((bits >> 3) & 1 == 1, np.nextafter(arr, np.inf), arr)
        return moved if isinstance(out, np.ndarray) else moved[()]


# numpy's transcendental ufuncs with CPU-specific kernels (numpy.lib.introspect.opt_func_info). The `**`
# operator reaches np.power without this module attribute, so it is not covered: the data code has none.
ONE_ULP_OFF = (
    "sin",
    "cos",
    "tan",
    "arcsin",
    "arccos",
    "arctan",
    "arctan2",
    "sinh",
    "cosh",
    "tanh",
    "arcsinh",
    "arccosh",
    "arctanh",
    "exp",
    "exp2",
    "expm1",
    "log",
    "log2",
    "log10",
    "log1p",
    "power",
    "cbrt",
)


def test_same_bytes_when_transcendental_functions_are_one_ulp_off(study, tmp_path, monkeypatch):
    real_sin, x = np.sin, np.linspace(0.0, 1.0, 101)
    for name in ONE_ULP_OFF:
        monkeypatch.setattr(np, name, _OneUlpOff(getattr(np, name)))
    assert (np.sin(x) != real_sin(x)).sum() > 20  # the emulation is on
    assert_same_files(file_hashes(build_study(tmp_path / "study")), study, "with sin, exp, ... one ulp off")


def test_cpu_independent_sin_and_exp_are_accurate():
    from gazemimic.data.portable import exp as _exp
    from gazemimic.data.portable import sin as _sin

    x = np.linspace(-300.0, 300.0, 200_001)
    assert np.max(np.abs(_sin(x) - np.sin(x))) < 1e-13
    y = np.linspace(-700.0, 0.0, 200_001)
    assert np.max(np.abs(_exp(y) / np.exp(y) - 1.0)) < 1e-13
    assert float(_exp(0.0)) == 1.0 and float(_sin(0.0)) == 0.0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--build"]:  # the subprocess of test_same_bytes_with_numpy_simd_kernels_off
        build_study(Path(sys.argv[2]))
        print(json.dumps(_dispatched_features()))
    else:  # re-record: print the table to paste into RECORDED
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            hashes = file_hashes(build_study(Path(tmp) / "study"))
        print("RECORDED = {\n" + "".join(f"    {k!r}: {v!r},\n" for k, v in hashes.items()) + "}")
