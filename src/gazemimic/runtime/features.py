"""One step of scene features from live entity state, and the model's ring buffer of steps.

Live features are computed by the training data's own code: the room's entity state that
`people.SceneTracker` makes of perception (`EntityStep`) becomes a one-step `SceneState` and goes
through `gazemimic.data.scene.feature_matrix`, so a column means on the robot exactly what it meant in
the scene matrix the model learned from.
"""

from __future__ import annotations

import numpy as np

from gazemimic.data.scenario import Scenario
from gazemimic.data.scene import SceneState, feature_matrix
from gazemimic.runtime.people import EntityStep


class FeatureBuilder:
    """EntityStep -> the scenario's feature row, through `feature_matrix` on a one-step SceneState.

    The one-step state is built once and its (E, 1) arrays are refilled in place each step (the
    state's fields are fixed, their contents are not), which spares the allocations of a new one.
    """

    def __init__(self, scenario: Scenario):
        self.sc = scenario
        self.entity_ids = [e.id for e in scenario.entities]
        self.is_person = np.array([e.kind == "person" for e in scenario.entities])
        n = len(self.entity_ids)
        self._state = SceneState(
            scenario=scenario,
            time_s=np.zeros(1),
            entity_ids=self.entity_ids,
            is_person=self.is_person,
            present=np.zeros((n, 1), dtype=bool),
            azimuth_deg=np.zeros((n, 1)),
            distance_m=np.zeros((n, 1)),
            action=np.zeros((n, 1), dtype=np.int8),
            talking=np.zeros((n, 1), dtype=bool),
            pointed_at=np.zeros((n, 1), dtype=bool),
            moving=np.zeros((n, 1), dtype=bool),
            stimuli={
                (e.id, stim): np.zeros(1, dtype=bool)
                for e in scenario.entities
                if e.kind == "object"
                for stim in e.stimuli
            },
        )

    def state(self, step: EntityStep) -> SceneState:
        """The one-step SceneState of `step` (the builder's own; valid until the next call)."""
        st = self._state
        st.time_s[0] = step.t
        st.present[:, 0] = step.present
        st.azimuth_deg[:, 0] = step.azimuth_deg
        st.distance_m[:, 0] = step.distance_m
        st.action[:, 0] = step.action
        st.talking[:, 0] = step.talking
        st.pointed_at[:, 0] = step.pointed_at
        st.moving[:, 0] = step.moving
        for key, arr in st.stimuli.items():
            arr[0] = bool(step.stimuli.get(key, False))
        return st

    def build(self, step: EntityStep) -> np.ndarray:
        """(n_features,) float32 in the scenario's feature order."""
        return feature_matrix(self.state(step))[0]


class RingBuffer:
    """The last `window` feature rows, oldest first, for the model's (1, window, n_features) input."""

    def __init__(self, window: int, n_features: int):
        self.window = window
        self._buf = np.zeros((1, window, n_features), dtype=np.float32)
        self.count = 0

    def push(self, row: np.ndarray) -> None:
        self._buf[0, :-1] = self._buf[0, 1:]
        self._buf[0, -1] = row
        self.count = min(self.count + 1, self.window)

    def clear(self) -> None:
        self._buf[:] = 0.0
        self.count = 0

    @property
    def full(self) -> bool:
        return self.count >= self.window

    def batch(self) -> np.ndarray:
        """The (1, window, n_features) model input (a view: copy it to keep it)."""
        return self._buf
