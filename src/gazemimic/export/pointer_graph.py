"""The pointer's deployable graph: the function of `ProbaModel(EntityPointer)`, with what training fixed
folded into a few matrices (#28 §4).

At batch 1 onnxruntime spends about 0.45 µs on each node whatever its size, and the training form
exports as 120 nodes (onnxruntime's optimised graph, scenario 2) of a few dozen numbers each. This
form computes the same numbers in 59:

- every cue is made of clamps of one affine map of the raw columns: one MatMul, one Clip, then one
  small matrix per entity (a read channel is its clamp; an action code's triangle is the difference of
  two thresholds' clamps; 1 - present is the mask's input, exact where the mask decides);
- the temporal features (now, share, onsets, offsets) are one matrix over [cues, rises] in time; the
  scorer's and the "ahead" net's first layers read them in one MatMul, with the static inputs (person,
  object, eccentricity), the per-entity bias and the mask folded into its per-entity bias and weights;
- the class integral's cdf differences are one matrix on 1 + erf, in the training form's arithmetic;
- the memory is `gazemimic.models.memory.recall`, the very function the training form calls.

The export stage's parity check compares this graph in onnxruntime with the training form in torch;
tests/export/test_pointer_graph.py compares the two in torch.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import torch
from torch import nn

from gazemimic.data.scenario import ACTION_CODES, MAX_ACTION_CODE
from gazemimic.models.memory import Tables, recall
from gazemimic.models.pointer import (
    ABSENT_MASK,
    ACTION_CHANNELS,
    CHANNELS,
    N_TEMPORAL,
    READ_CHANNELS,
    TAUS_S,
    EntityPointer,
)

D = torch.float64  # the folding's precision; the graph keeps float32


class PointerGraph(nn.Module):
    """raw windows x (B, T, F) -> (class probabilities (B, C), attention (B, E + 1)): the export's form
    of `ProbaModel(net, mean, std)` for a trained `EntityPointer` (see the module docstring)."""

    # the buffers registered in __init__: nn.Module's __getattr__ types them as Tensor | Module
    mean: torch.Tensor
    std: torch.Tensor
    unit_w: torch.Tensor
    unit_b: torch.Tensor
    cue_comb: torch.Tensor
    rise: torch.Tensor
    over_time: torch.Tensor
    lag_mix: torch.Tensor
    dir_w: torch.Tensor
    dir_b: torch.Tensor
    first_w: torch.Tensor
    first_b: torch.Tensor
    first_az: torch.Tensor
    edges: torch.Tensor
    cdf_diff: torch.Tensor
    cdf_ends: torch.Tensor
    memory_centre: torch.Tensor
    memory_steps: torch.Tensor
    memory_bias: torch.Tensor
    memory_delta: torch.Tensor

    def __init__(self, net: EntityPointer, mean, std) -> None:
        super().__init__()
        lay, T, F = net.layout, net.window, len(net.layout.columns)
        E, C, S, R, A = lay.n_entities, lay.n_classes, len(TAUS_S), len(READ_CHANNELS), len(ACTION_CHANNELS)
        self.window, self.n_entities, self.n_classes = T, E, C

        def param(t: torch.Tensor) -> torch.Tensor:
            return t.detach().to(D)

        mean = torch.as_tensor(np.asarray(mean, np.float64)).reshape(-1)
        std = torch.as_tensor(np.asarray(std, np.float64)).reshape(-1)
        self.scaled = not (bool((mean == 0).all()) and bool((std == 1).all()))
        self.register_buffer("mean", mean.float().reshape(1, 1, -1))
        self.register_buffer("std", std.float().reshape(1, 1, -1))
        is_person = param(net.is_person)
        log_gain = param(net.log_gain)
        gain = torch.where(is_person > 0, log_gain[1].exp(), log_gain[0].exp())

        # --- every cue is a sum of clamps: units clamp(x_t @ w + b, 0, 1), rows (entity, unit) ----------
        # per entity: the read channels, a constant 1, and the action code's thresholds h_k = clamp(code -
        # k + 1, 0, 1), k = 1 .. max + 1; then cues = comb @ units: the read channels, 1 - present (the
        # mask's, exact where it decides, as 1 - p is for p >= 0.5) and each action's triangle
        # relu(1 - |code - c|) = h_c - h_(c + 1)
        codes = [int(ACTION_CODES[a]) for a in ACTION_CHANNELS]
        thresholds = sorted({k for c in codes for k in (c, c + 1)})
        U, groups = R + 1 + len(thresholds), R + 1 + A
        self.units, self.groups = U, groups
        sel = param(net.sel).reshape(F, R, E)
        read_bias = param(net.read_bias).reshape(R, E)
        action = param(net.action_col) * MAX_ACTION_CODE  # (F, E)
        W = torch.zeros(E, U, F, dtype=D)
        b = torch.zeros(E, U, dtype=D)
        W[:, :R] = sel.permute(2, 1, 0)
        b[:, :R] = read_bias.T
        b[:, R] = 1.0
        for i, k in enumerate(thresholds):
            W[:, R + 1 + i] = action.T
            b[:, R + 1 + i] = 1.0 - k
        W, b = W.reshape(E * U, F), b.reshape(-1)
        comb = torch.zeros(groups, U, dtype=D)
        comb[:R, :R] = torch.eye(R, dtype=D)
        comb[R, R], comb[R, READ_CHANNELS.index("present")] = 1.0, -1.0
        for a, c in enumerate(codes):
            comb[R + 1 + a, R + 1 + thresholds.index(c)] = 1.0
            comb[R + 1 + a, R + 1 + thresholds.index(c + 1)] = -1.0
        self.register_buffer("unit_w", W.float())
        self.register_buffer("unit_b", b.float().reshape(-1, 1))
        self.register_buffer("cue_comb", comb.float())

        # --- over time: rises, then now / share / onsets / offsets as one matrix ---------------------
        rise = torch.zeros(T, T - 1, dtype=D)
        rise[1:] += torch.eye(T - 1, dtype=D)
        rise[:-1] -= torch.eye(T - 1, dtype=D)
        level, decay = param(net.level_weights), param(net.step_decay)  # (2 + S, T), (S, T - 1)
        over = torch.zeros(N_TEMPORAL, 2 * T - 1, dtype=D)
        over[0, :T], over[1, :T] = level[0], level[1]
        over[2 : 2 + S, T:] = decay
        over[2 + S :, :T] = -level[2:]
        over[2 + S :, T:] = decay
        self.register_buffer("rise", rise.float())
        self.register_buffer("over_time", over.T.contiguous().float())  # (2T - 1, N_TEMPORAL)

        # --- direction: the lag mix in time, then columns -> each entity's azimuth * gain; "ahead" is 0 -
        mix = torch.zeros(T, 1, dtype=D)
        for step, weight in zip(net.lag_steps.tolist(), torch.softmax(param(net.lag_logits), 0)):
            mix[step, 0] += weight
        dir_w = torch.zeros(E + 1, F, dtype=D)
        dir_w[:E] = (param(net.azimuth_col) * 90.0 * is_person * gain).T
        dir_b = torch.zeros(E + 1, 1, dtype=D)
        dir_b[:E, 0] = param(net.object_az) * gain
        self.register_buffer("lag_mix", mix.float())
        self.register_buffer("dir_w", dir_w.float())
        self.register_buffer("dir_b", dir_b.float())

        # --- the first layers of the scorer and of "ahead", and the mask, on (group, feature) -------
        scorer = [cast(nn.Linear, net.scorer[i]) for i in (0, 2, 4)]  # Linear, SiLU, Linear, SiLU, Linear
        ahead = [cast(nn.Linear, net.ahead[i]) for i in (0, 2)]
        W1, b1 = param(scorer[0].weight), param(scorer[0].bias)
        Wa, ba = param(ahead[0].weight), param(ahead[0].bias)
        H, Ha, Q = W1.shape[0], Wa.shape[0], len(CHANNELS)
        first = torch.zeros(groups * N_TEMPORAL, H + Ha + 1, dtype=D)
        for g, name in [*enumerate(READ_CHANNELS), *((R + 1 + a, n) for a, n in enumerate(ACTION_CHANNELS))]:
            q = CHANNELS.index(name)
            for j in range(N_TEMPORAL):  # the training form's order: now and share by channel, then per scale
                if j < 2:
                    i = j * Q + q
                elif j < 2 + S:
                    i = 2 * Q + q * S + (j - 2)
                else:
                    i = 2 * Q + Q * S + q * S + (j - 2 - S)
                first[g * N_TEMPORAL + j, :H] = W1[:, i]
                first[g * N_TEMPORAL + j, H : H + Ha] = Wa[:, i]
        # group R is 1 - present: its "now" times -1e4 is the mask
        first[R * N_TEMPORAL, H + Ha] = -ABSENT_MASK
        static = Q * N_TEMPORAL  # person, object, |azimuth| / 90
        first_b = torch.zeros(E, H + Ha + 1, dtype=D)

        def by_kind(w: torch.Tensor) -> torch.Tensor:  # (E, width): the person and object inputs' share
            return torch.outer(is_person, w[:, static]) + torch.outer(1 - is_person, w[:, static + 1])

        first_b[:, :H] = b1 + by_kind(W1)
        first_b[:, H : H + Ha] = ba + by_kind(Wa)
        first_b[:, H + Ha] = param(scorer[2].bias) + param(net.entity_bias)
        first_az = torch.zeros(E, H + Ha + 1, dtype=D)  # times |direction| = |azimuth| * gain
        first_az[:, :H] = torch.outer(1.0 / (90.0 * gain), W1[:, static + 2])
        first_az[:, H : H + Ha] = torch.outer(1.0 / (90.0 * gain), Wa[:, static + 2])
        self.split = [H, Ha, 1]
        self.register_buffer("first_w", first.float())
        self.register_buffer("first_b", first_b.float())
        self.register_buffer("first_az", first_az.float())
        self.scorer_mid = nn.Linear(H, H)
        self.scorer_mid.load_state_dict(scorer[1].state_dict())
        self.scorer_out = nn.Linear(H, 1, bias=False)
        self.scorer_out.load_state_dict({"weight": scorer[2].weight.detach()})
        self.ahead_out = nn.Linear(Ha, 1)
        self.ahead_out.load_state_dict(ahead[1].state_dict())

        # --- the class integral: erf((edge - direction) / (sqrt 2 spread)), then cdf differences ------
        spread = float(net.log_spread.detach().exp())
        slope = float(torch.nn.functional.softplus(net.spread_slope.detach()))
        self.spread_at0, self.spread_per_deg = math.sqrt(2.0) * spread, math.sqrt(2.0) * spread * slope / 90.0
        self.register_buffer("edges", net.inner_edges.reshape(1, 1, -1).clone())
        # cdf = (1 + erf) / 2 and the classes' differences of it, in the training form's arithmetic: a far
        # class's probability is a difference of two numbers near 1, and the memory may lift it
        diff = torch.zeros(C - 1, C)
        for k in range(C - 1):
            diff[k, k], diff[k, k + 1] = 0.5, -0.5
        ends = torch.zeros(C)
        ends[-1] = 1.0  # the last class is 1 - cdf
        self.register_buffer("cdf_diff", diff)
        self.register_buffer("cdf_ends", ends)

        self.memory = net.memory_windows > 0
        if self.memory:
            for name, value in net.memory_tables()._asdict().items():
                self.register_buffer(f"memory_{name}", value)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        E, silu = self.n_entities, torch.nn.functional.silu
        if self.scaled:  # as the training form scales: a present cue of 1 must stay 1 (the mask is 1e4 wide)
            x = (x - self.mean) / self.std
        xt = x.transpose(1, 2)  # (B, F, T)
        units = (torch.matmul(self.unit_w, xt) + self.unit_b).clamp(0.0, 1.0)  # (B, E * U, T)
        cues = torch.matmul(self.cue_comb, units.reshape(-1, E, self.units, self.window))  # (B, E, groups, T)
        rises = torch.relu(torch.matmul(cues, self.rise))
        feats = torch.matmul(torch.cat([cues, rises], dim=-1), self.over_time)  # (B, E, groups, N_TEMPORAL)
        direction = torch.matmul(self.dir_w, torch.matmul(xt, self.lag_mix)) + self.dir_b  # (B, E + 1, 1)
        size = direction.abs()
        first = torch.matmul(feats.reshape(-1, E, self.groups * N_TEMPORAL), self.first_w)
        first = first + self.first_b + size[:, :E] * self.first_az
        h, a, mask = torch.split(first, self.split, dim=-1)
        score = (self.scorer_out(silu(self.scorer_mid(silu(h)))) + mask).reshape(-1, E)
        ahead = self.ahead_out(silu(a.mean(dim=1)))  # (B, 1)
        attention = torch.softmax(torch.cat([score, ahead], dim=-1), dim=-1)
        z_edge = (self.edges - direction) / (self.spread_at0 + self.spread_per_deg * size)  # (B, E + 1, C - 1)
        per_entity = torch.matmul(1.0 + torch.erf(z_edge), self.cdf_diff) + self.cdf_ends  # (B, E + 1, C)
        log_p = torch.log(torch.matmul(attention.unsqueeze(1), per_entity).clamp_min(1e-7))  # (B, 1, C)
        if self.memory:
            tables = Tables(self.memory_centre, self.memory_steps, self.memory_bias, self.memory_delta)
            log_p = log_p + recall(x, tables, self.window)
        return torch.softmax(log_p, dim=-1).reshape(-1, self.n_classes), attention
