"""`robot --perception replay:PATH` reads its scenario through load_scenario, so the scenario limits hold there too."""

from __future__ import annotations

import pytest
import yaml
from rt_helpers import SCENARIO2

from gazemimic.runtime.perception import ReplaySource
from tests.conftest import refused_within_memory


@pytest.mark.parametrize("changes", [{"step_s": 1e-7}, {"duration_s": 1e9}], ids=["step-too-fine", "duration-too-long"])
def test_replay_refuses_a_scenario_of_too_many_steps_before_building_it(tmp_path, changes):
    """#12 case 11: replay of a `step_s: 1e-7` scenario hung while its scene was built."""
    path = tmp_path / "fine.yaml"
    path.write_text(yaml.safe_dump({**yaml.safe_load(SCENARIO2.read_text()), **changes}, sort_keys=False))
    _, peak = refused_within_memory(lambda: ReplaySource(path), rf"^{path}: (step_s|duration_s)")
    assert peak < 20e6, f"{peak / 1e6:.0f} MB allocated before the refusal"  # no scene was built
