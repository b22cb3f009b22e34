"""The entity-pointer model: where people look, as a choice among the scene's entities.

The paper's networks read the columns as anonymous numbers, so "the door channel turned on" only
means "look at class 6" if that was seen in training, and a person's cue is tied to the slot it sits
in. The pointer reads the same raw window (batch, 30, F) but through the scenario's *layout*: every
column names its entity and kind, so the model sees entities, each with a direction and a history of
cues. One scorer network, shared by every entity, turns an entity's cue history into a salience
score; a softmax over the present entities plus a learned "ahead / none" option gives the attention;
the attended direction (a person's as a learned mix of where it is now and was 0.5 s and 1 s ago:
heads lag behind a walker), with a learned head gain per kind, person or object (heads under-shoot,
the eyes do the rest) and spread, is integrated over the class edges into class probabilities:

    p(class k) = sum_e a_e * [Phi((b_k+1 - g_e*az_e) / s_e) - Phi((b_k - g_e*az_e) / s_e)]

with the outer classes open-ended, as labelling puts yaw beyond the outer edges there.

What the scorer reads per entity and step (channels shared by every scenario, so a trained scorer
can be re-targeted to another room): person cues talking, walking, waving, arms crossed,
conversation, entering/exiting, pointing (decoded from the action code), moving, near, pointed at;
object cues "a visual stimulus on" and "a sound stimulus on" (modalities from the scenario file);
presence. A cue a scenario lacks is absent (zero), not an error. Over the 30-step window each
channel becomes: on now, share of the window on, and onset and offset recencies at three time scales.
Plus static inputs (person/object, eccentricity |az|/90) and a small per-entity bias (the residual:
who this is, weight-decayed so that it cannot override the cues of an unseen situation; it is zero
for an entity of another room).

A memory of what it has seen: after fitting, the training part's distinct windows are stored with
the correction that turns the pointer's prediction there into the participants' own distribution
(log q - log p). A new window adds the corrections of the stored windows it (nearly) equals, weighted
by a narrow kernel on the raw features, so on a moment seen in training the model gives what people
did there (as the paper's networks, which memorise the timeline), while on an unseen moment every
kernel weight is ~0 and the pointer alone decides. It is built from the training part only, and it
is dropped when the model is re-targeted to another room (its windows belong to the old columns).
The windows are kept as the stretches of scene they cover (`gazemimic.models.memory`).

Outputs: ``forward`` gives log-probabilities (so softmax(forward(x)) = p, the "logits" contract of
the other models); ``attention`` gives (batch, E + 1) over the layout's entities and "ahead".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from gazemimic.data.scenario import ACTION_CODES, MAX_ACTION_CODE, Scenario
from gazemimic.models.memory import Tables, recall_blocks, stretches, tables

AHEAD = "ahead"
# action codes decoded into their own cue channels (idle = 0 is no cue)
ACTION_CHANNELS = ("walking", "waving", "arms_crossed", "conversation", "entering", "pointing")
# per-entity on/off channels, in this order
CHANNELS = ("talking", *ACTION_CHANNELS, "moving", "near", "pointed_at", "visual", "sound", "present")
READ_CHANNELS = tuple(c for c in CHANNELS if c not in ACTION_CHANNELS)  # the channels read straight from columns
_DIRECT = {"talking": "talking", "moving": "moving", "near": "near", "pointed_at": "pointed_at", "present": "present"}
TAUS_S = (0.3, 1.0, 3.0)  # onset/offset recency time scales
N_TEMPORAL = 2 + 2 * len(TAUS_S)  # now, share, onset x taus, offset x taus
N_STATIC = 3  # is person, is object, eccentricity
N_SCORER_IN = len(CHANNELS) * N_TEMPORAL + N_STATIC
# the learned state that holds no room: what a re-targeted model keeps
SHARED_STATE = ("scorer.", "ahead.", "log_gain", "log_spread", "spread_slope", "lag_logits")
AZIMUTH_LAGS = (0, 5, 10)  # steps back: a person's direction is a learned mix of now, 0.5 s and 1 s ago
MEMORY_SMOOTHING = 0.02  # share of the stored distribution spread evenly (no class gets log 0)
ABSENT_MASK = 1e4  # taken off an absent entity's score: it gets no attention (the ONNX graph folds the same)


@dataclass(frozen=True)
class PointerLayout:
    """Which column is which cue of which entity, and where each entity is; from the scenario file."""

    entity_ids: tuple[str, ...]
    is_person: tuple[bool, ...]
    object_azimuth_deg: tuple[float, ...]  # objects' fixed direction; 0 for persons (read from x)
    columns: tuple[tuple[int, str], ...]  # per feature column: (entity index, feature kind)
    modalities: tuple[tuple[str, ...], ...]  # per feature column: the stimulus modalities (objects)
    class_edges_deg: tuple[float, ...]
    step_s: float

    @classmethod
    def from_scenario(cls, sc: Scenario, class_edges_deg) -> PointerLayout:
        ids = tuple(e.id for e in sc.entities)
        columns, modalities = [], []
        for feat in sc.features:
            ent = sc.entity(feat.entity)
            columns.append((ids.index(feat.entity), feat.kind))
            mods = sorted({m for s in feat.stimuli for m in ent.stimuli.get(s, [])}) if ent.kind == "object" else []
            modalities.append(tuple(mods))
        return cls(
            ids,
            tuple(e.kind == "person" for e in sc.entities),
            tuple(float(e.azimuth_deg) if e.kind == "object" else 0.0 for e in sc.entities),
            tuple(columns),
            tuple(modalities),
            tuple(float(b) for b in class_edges_deg),
            float(sc.step_s),
        )

    @property
    def n_entities(self) -> int:
        return len(self.entity_ids)

    @property
    def n_classes(self) -> int:
        return len(self.class_edges_deg) - 1

    def to_dict(self) -> dict:
        """The card's account of the layout (entities, directions, modalities)."""
        ents = []
        for i, eid in enumerate(self.entity_ids):
            cols = [j for j, (e, _) in enumerate(self.columns) if e == i]
            mods = sorted({m for j in cols for m in self.modalities[j]})
            ents.append(
                {
                    "id": eid,
                    "kind": "person" if self.is_person[i] else "object",
                    "azimuth_deg": None if self.is_person[i] else self.object_azimuth_deg[i],
                    "direction": "azimuth column" if self.is_person[i] else "fixed (scenario file)",
                    "modalities": mods,
                    "columns": cols,
                }
            )
        return {
            "entities": ents,
            "attention": [*self.entity_ids, AHEAD],
            "columns": [
                {"entity": self.entity_ids[e], "kind": k, "modalities": list(m)}
                for (e, k), m in zip(self.columns, self.modalities)
            ],
            "class_edges_deg": list(self.class_edges_deg),
            "step_s": self.step_s,
        }

    @classmethod
    def from_dict(cls, d: dict) -> PointerLayout:
        ids = tuple(e["id"] for e in d["entities"])
        return cls(
            ids,
            tuple(e["kind"] == "person" for e in d["entities"]),
            tuple(float(e["azimuth_deg"] or 0.0) for e in d["entities"]),
            tuple((ids.index(c["entity"]), c["kind"]) for c in d["columns"]),
            tuple(tuple(c["modalities"]) for c in d["columns"]),
            tuple(float(b) for b in d["class_edges_deg"]),
            float(d["step_s"]),
        )


def _selection(layout: PointerLayout, n_features: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(F, Q', E) weights from columns to the on/off channels read straight from them (`READ_CHANNELS`), (F, E)
    from columns to each person's action code, (F, E) from columns to each person's azimuth (zero where
    a scenario has no such column)."""
    q_index = {c: i for i, c in enumerate(READ_CHANNELS)}
    sel = torch.zeros(n_features, len(READ_CHANNELS), layout.n_entities)
    action_col = torch.zeros(n_features, layout.n_entities)
    azimuth = torch.zeros(n_features, layout.n_entities)
    for j, (e, kind) in enumerate(layout.columns):
        if kind in _DIRECT:
            sel[j, q_index[_DIRECT[kind]], e] = 1.0
        elif kind == "stimulus":
            for m in layout.modalities[j]:
                sel[j, q_index[m], e] = 1.0
        elif kind == "action":
            action_col[j, e] = 1.0
        elif kind == "azimuth":
            azimuth[j, e] = 1.0
    return sel, action_col, azimuth


class EntityPointer(nn.Module):
    """x (B, T, F) raw scene features -> log class probabilities (B, C); see the module docstring."""

    # the buffers registered in __init__: nn.Module's __getattr__ types them as Tensor | Module
    sel: torch.Tensor
    action_col: torch.Tensor
    azimuth_col: torch.Tensor
    action_codes: torch.Tensor
    read_bias: torch.Tensor
    is_person: torch.Tensor
    object_az: torch.Tensor
    level_weights: torch.Tensor
    step_decay: torch.Tensor
    lag_steps: torch.Tensor
    inner_edges: torch.Tensor
    memory_steps: torch.Tensor
    memory_starts: torch.Tensor
    memory_delta: torch.Tensor

    def __init__(
        self,
        layout: PointerLayout,
        *,
        n_features: int = 24,
        window: int = 30,
        hidden: int = 16,
        entity_bias: bool = True,
    ) -> None:
        super().__init__()
        if len(layout.columns) != n_features:
            raise ValueError(f"the layout maps {len(layout.columns)} columns, the input has {n_features}")
        self.layout = layout
        self.window = window
        sel, action_col, azimuth = _selection(layout, n_features)
        self.register_buffer("sel", sel.reshape(n_features, -1))
        self.register_buffer("action_col", action_col)
        self.register_buffer("azimuth_col", azimuth)
        self.register_buffer("action_codes", torch.tensor([float(ACTION_CODES[a]) for a in ACTION_CHANNELS]))
        has_present = torch.zeros(layout.n_entities)
        for e, kind in layout.columns:
            if kind == "present":
                has_present[e] = 1.0
        # objects are always there; a person with no presence column counts as present
        bias = torch.zeros(len(READ_CHANNELS), layout.n_entities)
        bias[READ_CHANNELS.index("present")] = 1.0 - has_present
        self.register_buffer("read_bias", bias.reshape(-1), persistent=False)
        self.register_buffer("is_person", torch.tensor([float(p) for p in layout.is_person]))
        self.register_buffer("object_az", torch.tensor(layout.object_azimuth_deg))
        lags = torch.arange(window - 1, -1, -1, dtype=torch.float32) * layout.step_s  # age of each step
        decay = torch.stack([torch.exp(-lags / tau) for tau in TAUS_S])  # (S, T)
        # _over_time(): the level rows give now (the last step), share (the mean) and, per time scale,
        # the decayed sum of the steps' changes (onsets - offsets); a change at step t weighs decay[:, t]
        level = torch.zeros(2 + len(TAUS_S), window)
        level[0, -1], level[1] = 1.0, 1.0 / window
        level[2:, 1:] += decay[:, 1:]
        level[2:, :-1] -= decay[:, 1:]
        self.register_buffer("level_weights", level, persistent=False)
        self.register_buffer("step_decay", decay[:, 1:].contiguous(), persistent=False)
        self.register_buffer(
            "lag_steps", torch.tensor([max(window - 1 - lag, 0) for lag in AZIMUTH_LAGS]), persistent=False
        )
        edges = torch.tensor(layout.class_edges_deg[1:-1], dtype=torch.float32)
        self.register_buffer("inner_edges", edges)
        self.scorer = nn.Sequential(
            nn.Linear(N_SCORER_IN, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 1)
        )
        self.ahead = nn.Sequential(nn.Linear(N_SCORER_IN, hidden), nn.SiLU(), nn.Linear(hidden, 1))
        self.entity_bias = nn.Parameter(torch.zeros(layout.n_entities), requires_grad=entity_bias)
        self.log_gain = nn.Parameter(torch.full((2,), math.log(0.85)))  # objects, persons
        self.log_spread = nn.Parameter(torch.tensor(math.log(12.0)))  # degrees
        self.spread_slope = nn.Parameter(torch.tensor(0.0))  # extra spread per 90 deg of eccentricity
        self.lag_logits = nn.Parameter(torch.tensor([2.0] + [0.0] * (len(AZIMUTH_LAGS) - 1)))
        # the memory (see the module docstring): empty until `build_memory`; the stretches' steps, the
        # stored window that starts at each step (-1 where none), and each window's correction
        self.register_buffer("memory_steps", torch.zeros(0, n_features))
        self.register_buffer("memory_starts", torch.zeros(0, dtype=torch.long))
        self.register_buffer("memory_delta", torch.zeros(0, layout.n_classes))

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # the memory's size is the training part's, known only from the state being loaded
        for name in ("memory_steps", "memory_starts", "memory_delta"):
            if prefix + name in state_dict:
                setattr(self, name, torch.zeros_like(state_dict[prefix + name]))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    @torch.no_grad()
    def build_memory(self, X: torch.Tensor, target: torch.Tensor) -> None:
        """Store the distinct training windows X (M, T, F) with their class distributions (M, C)."""
        self.clear_memory()
        was_training = self.training
        self.eval()
        C = self.layout.n_classes
        log_q = torch.log(target * (1.0 - MEMORY_SMOOTHING) + MEMORY_SMOOTHING / C)
        delta = log_q - self.forward(X)
        steps, starts = stretches(X.reshape(len(X), self.window, -1).cpu().numpy())
        self.memory_steps = torch.from_numpy(steps).to(X)
        self.memory_starts = torch.from_numpy(starts).to(X.device)
        self.memory_delta = delta
        self.train(was_training)

    def clear_memory(self) -> None:
        self.memory_steps = self.memory_steps.new_zeros(0, self.memory_steps.shape[1])
        self.memory_starts = self.memory_starts.new_zeros(0)
        self.memory_delta = self.memory_delta.new_zeros(0, self.memory_delta.shape[1])

    @property
    def memory_windows(self) -> int:
        """How many training windows the memory holds."""
        return len(self.memory_delta)

    def memory_tables(self) -> Tables:
        return tables(self.memory_steps, self.memory_starts, self.memory_delta, self.window)

    def recall(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C) the memory's log-probability correction for raw windows x (zero for unseen ones)."""
        return recall_blocks(x, self.memory_tables(), self.window)

    # --- pieces ---------------------------------------------------------------------------------------

    def cues(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(channels read from columns (T, B, R, E) and decoded actions (T, B, A, E), both in [0, 1],
        azimuth (B, E) deg at the last step, present (B, E) at the last step).

        Time leads and the two groups stay apart: the temporal features are then plain matrix products
        over the steps, with no copy of the cues (reshuffling them cost more than the rest of a step)."""
        # Only the batch is left to the input's shape (-1): the other sizes are the layout's, so the
        # exported graph carries no Shape/Gather/Concat plumbing for them (#28 §4: a third of its nodes)
        T, F, E = self.window, len(self.layout.columns), self.layout.n_entities
        xt = x.transpose(0, 1).contiguous()  # (T, B, F)
        # objects and a person with no presence column count as present: a bias on the presence channel
        read = (
            torch.addmm(self.read_bias, xt.reshape(-1, F), self.sel)
            .clamp(0.0, 1.0)
            .reshape(T, -1, len(READ_CHANNELS), E)
        )
        code = (xt @ self.action_col) * MAX_ACTION_CODE  # (T, B, E)
        # triangular one-hot: exact on the integer codes, continuous in between
        actions = torch.relu(1.0 - (code.unsqueeze(2) - self.action_codes.unsqueeze(-1)).abs())  # (T, B, A, E)
        # where a person was over the last second: heads lag behind a person who moves
        lagged = xt[self.lag_steps] @ self.azimuth_col  # (L, B, E)
        mix = torch.softmax(self.lag_logits, dim=0).reshape(-1, 1, 1)
        az = (lagged * mix).sum(dim=0) * 90.0 * self.is_person + self.object_az
        return read, actions, az, read[-1, :, -1]

    def _over_time(self, cues: torch.Tensor, q: int) -> torch.Tensor:
        """(N_TEMPORAL, B, q, E) of cues (T, B, q, E): now, share, onsets and offsets per time scale."""
        flat = cues.reshape(self.window, -1)
        rise = torch.relu(flat[1:] - flat[:-1])  # the first step has no rise or fall
        level = self.level_weights @ flat  # now, share, and each scale's sum of steps (rises - falls)
        onset = self.step_decay @ rise
        return torch.cat([level[:2], onset, onset - level[2:]]).reshape(N_TEMPORAL, -1, q, self.layout.n_entities)

    def temporal(self, read: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(B, E, Q * N_TEMPORAL): now, share on, onset/offset recencies of every channel (CHANNELS
        order; per channel q its onsets at q * S + s, as the scorer reads them)."""
        r, a = self._over_time(read, len(READ_CHANNELS)), self._over_time(actions, len(ACTION_CHANNELS))
        full = torch.cat([r[:, :, :1], a, r[:, :, 1:]], dim=2)  # (N_TEMPORAL, B, Q, E): small
        Q, E, S = len(CHANNELS), self.layout.n_entities, len(TAUS_S)
        now_share = full[:2].permute(1, 3, 0, 2).reshape(-1, E, 2 * Q)
        onset = full[2 : 2 + S].permute(1, 3, 2, 0).reshape(-1, E, Q * S)
        offset = full[2 + S :].permute(1, 3, 2, 0).reshape(-1, E, Q * S)
        return torch.cat([now_share, onset, offset], dim=-1)

    def scores(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(attention logits (B, E + 1), entity azimuth (B, E))."""
        read, actions, az, present = self.cues(x)
        feats = self.temporal(read, actions)
        person = self.is_person + 0.0 * az  # (B, E) by broadcasting, not by the input's shape
        static = torch.stack([person, 1.0 - person, az.abs() / 90.0], dim=-1)
        inp = torch.cat([feats, static], dim=-1)
        s = self.scorer(inp).squeeze(-1) + self.entity_bias
        s = s - ABSENT_MASK * (1.0 - present)  # an absent person gets no attention
        ahead = self.ahead(inp.mean(dim=1))  # (B, 1): from the scene as a whole
        return torch.cat([s, ahead], dim=-1), az

    def attention(self, x: torch.Tensor) -> torch.Tensor:
        """(B, E + 1): the probability of each entity of the layout and of "ahead"."""
        logits, _ = self.scores(x)
        return torch.softmax(logits, dim=-1)

    def class_proba(self, attention: torch.Tensor, az: torch.Tensor) -> torch.Tensor:
        """(B, C): the attended directions (gain, spread) integrated over the class edges."""
        gain = torch.exp(self.log_gain[0]) * (1.0 - self.is_person) + torch.exp(self.log_gain[1]) * self.is_person
        direction = torch.nn.functional.pad(az * gain, (0, 1), value=0.0)  # (B, E + 1), ahead = 0
        spread = torch.exp(self.log_spread) * (
            1.0 + torch.nn.functional.softplus(self.spread_slope) * direction.abs() / 90.0
        )
        z = (self.inner_edges.reshape(1, 1, -1) - direction.unsqueeze(-1)) / spread.unsqueeze(-1)  # (B, E+1, C-1)
        cdf = 0.5 * (1.0 + torch.erf(z / math.sqrt(2.0)))
        pad = torch.nn.functional.pad
        per_entity = pad(cdf, (0, 1), value=1.0) - pad(cdf, (1, 0), value=0.0)  # (B, E+1, C)
        return torch.einsum("be,bec->bc", attention, per_entity)

    def proba_and_attention(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, az = self.scores(x)
        att = torch.softmax(logits, dim=-1)
        return self.class_proba(att, az), att

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        proba, _ = self.proba_and_attention(x)
        return self._with_memory(x, proba)

    def _with_memory(self, x: torch.Tensor, proba: torch.Tensor) -> torch.Tensor:
        log_p = torch.log(proba.clamp_min(1e-7))
        if self.memory_windows == 0:
            return log_p
        return torch.log_softmax(log_p + self.recall(x), dim=-1)

    def logits_and_attention(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(log class probabilities, memory included; attention): one scoring pass for the export."""
        proba, att = self.proba_and_attention(x)
        return self._with_memory(x, proba), att

    def regularization_loss(self) -> torch.Tensor:
        """Keeps the per-entity residual small: the cues, not who it is, should decide an unseen moment."""
        return 1e-2 * self.entity_bias.square().sum()


def retarget_state(state: dict, source: PointerLayout, target: PointerLayout) -> dict:
    """A trained pointer's state_dict for another layout: the shared scorer, head gain and spread kept,
    the per-entity residual carried over by entity id (zero for an entity the source room lacks), the
    memory kept only for the very same layout (its windows are in the source's columns)."""
    if source == target:
        return dict(state)
    out = {k: v for k, v in state.items() if k.startswith(SHARED_STATE)}
    bias = torch.zeros(target.n_entities)
    for i, eid in enumerate(target.entity_ids):
        if eid in source.entity_ids and source.is_person[source.entity_ids.index(eid)] == target.is_person[i]:
            bias[i] = state["entity_bias"][source.entity_ids.index(eid)]
    out["entity_bias"] = bias
    return out
