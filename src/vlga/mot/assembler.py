"""The generic MoT assembler: builds the layer stack from any ordered set of experts and runs it.

It knows no expert by name. Per layer every present expert applies its pre-norm and Q/K/V, RoPE is applied,
all Q/K/V are concatenated (after any cached prefix K/V), one attention call runs under the composed mask,
and the result is split back to each expert's O-projection and FFN.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from einops import repeat
from torch import Tensor, nn
from torch.utils.checkpoint import checkpoint

from vlga.mot.attention import AttentionPlan
from vlga.mot.mask import TokenMeta, VisibilityRules
from vlga.mot.protocol import ExpertProtocol, RotarySpec
from vlga.mot.stream import Stream
from vlga.nn.rope import InterleavedMRoPE, apply_rope

#: Rotary base when no expert brings its own (Qwen3-VL's), so a MoT of fresh experts behaves like one with U.
DEFAULT_ROPE_THETA = 5_000_000.0
#: Split attention plans a MoT keeps for reuse (:meth:`MoT._split_attention`), the oldest dropped first.
SPLIT_PLANS_KEPT = 16


@dataclass
class MoTConfig:
    """rope_theta / mrope_section: the shared rotary embedding. Leave them None: the MoT takes the one of the
    expert that owns it (a pretrained VLM's ``rope``); with no owner, theta 5e6 and head_dim/2 split into
    near-thirds. A value set here must agree with the owner's.
    attention_backend: sdpa (dense boolean mask; CPU default) or flex (block mask; GPU)."""

    rope_theta: float | None = None
    mrope_section: list[int] | None = None
    attention_backend: str = "sdpa"


@dataclass(frozen=True)
class KVPrefix:
    """Immutable per-layer keys/values (after RoPE) of experts already run; later experts attend over it.

    keys/values: one (B, Hkv, Np, Dh) tensor per layer; meta: the prefix tokens' mask metadata;
    next_position (B,): the first 1-D position id after the prefix; experts: names it holds, in order.
    """

    keys: tuple[Tensor, ...]
    values: tuple[Tensor, ...]
    meta: TokenMeta
    next_position: Tensor
    experts: tuple[str, ...]

    @property
    def length(self) -> int:
        return self.meta.length


@dataclass(frozen=True)
class CallPlan:
    """What one MoT call needs besides the tokens (:meth:`MoT.prepare`), shared by every layer.

    names / lengths: the streams run, in MoT order, and their token counts; attention: the mask over the
    prefix's and these tokens' keys; cos / sin: per stream (B, N, head_dim) RoPE tables; k_meta: the keys'
    mask metadata; next_position (B,): the first 1-D id after these streams; prefix_experts: the prefix's.
    """

    names: tuple[str, ...]
    lengths: tuple[int, ...]
    attention: AttentionPlan
    cos: tuple[Tensor, ...]
    sin: tuple[Tensor, ...]
    k_meta: TokenMeta
    next_position: Tensor
    prefix_experts: tuple[str, ...]


@dataclass
class MoTOutput:
    hidden: dict[str, Tensor]  # per expert (B, N, D) after its final norm
    prefix: KVPrefix | None  # the input prefix extended by this call's experts, when requested


class MoT(nn.Module):
    """Error messages name keys relative to the policy block (``experts.<name>.config.<key>``)."""

    def __init__(self, experts: Mapping[str, ExpertProtocol], config: MoTConfig | None = None):
        super().__init__()
        if not experts:
            raise ValueError("experts: at least one expert is required")
        self.config = config or MoTConfig()
        names = list(experts)
        first = experts[names[0]].config
        for name in names[1:]:
            c = experts[name].config
            for key in ("num_heads", "num_kv_heads", "head_dim", "num_layers"):
                if getattr(c, key) != getattr(first, key):
                    raise ValueError(f"experts.{name}.config.{key} = {getattr(c, key)} differs from "
                                     f"{names[0]}'s {getattr(first, key)}; all experts must agree on "
                                     "num_heads, num_kv_heads, head_dim and num_layers")
        if first.num_heads % first.num_kv_heads:
            raise ValueError(f"experts.{names[0]}.config.num_heads = {first.num_heads} is not a multiple of "
                             f"num_kv_heads {first.num_kv_heads}")
        self.experts = nn.ModuleDict(experts)
        self.names = names
        self.num_layers = first.num_layers
        self.rules = VisibilityRules.build(names, {n: e.sees for n, e in experts.items()},
                                           {n: e.pattern for n, e in experts.items()})
        self._check_triangular()
        rope = self._shared_rope(experts, first.head_dim)
        self.rope = InterleavedMRoPE(first.head_dim, rope.theta, rope.sections)
        self._split_plans: dict[tuple[int, ...], tuple[TokenMeta, TokenMeta, AttentionPlan]] = {}

    def _shared_rope(self, experts: Mapping[str, ExpertProtocol], head_dim: int) -> RotarySpec:
        """The one RoPE of every stream: MoTConfig's fields where set, else the owning expert's, else the
        default; every owner must agree with the result."""
        owners = {n: e.rope for n, e in experts.items() if e.rope is not None}
        half = head_dim // 2
        default = RotarySpec(DEFAULT_ROPE_THETA, (half - 2 * (half // 3), half // 3, half // 3))
        base = next(iter(owners.values()), default)
        theta = float(self.config.rope_theta if self.config.rope_theta is not None else base.theta)
        sections = tuple(self.config.mrope_section or base.sections)
        for name, spec in owners.items():
            if (float(spec.theta), tuple(spec.sections)) != (theta, sections):
                raise ValueError(f"experts.{name}: its RoPE (theta {spec.theta}, mrope_section "
                                 f"{list(spec.sections)}) differs from the MoT's (theta {theta}, mrope_section "
                                 f"{list(sections)}); the MoT applies one RoPE to all experts")
        return RotarySpec(theta, sections)

    def _check_triangular(self) -> None:
        # An expert may only see experts listed before it: the mask is then block lower-triangular, so any
        # leading run of experts can be computed alone and cached as a prefix.
        for qi, q in enumerate(self.names):
            for k in self.experts[q].sees:
                if self.names.index(k) > qi:
                    raise ValueError(f"experts.{q}.config.sees: '{k}' comes after it in experts; list '{k}' "
                                     f"before '{q}' (an expert may only see experts listed before it)")

    def closure(self, needed: set[str]) -> list[str]:
        """Experts that must run for ``needed`` to be computed, in MoT order."""
        todo, out = list(needed), set()
        while todo:
            n = todo.pop()
            if n not in self.experts:
                raise KeyError(f"expert '{n}' is not configured (configured: {', '.join(self.names)})")
            if n not in out:
                out.add(n)
                todo.extend(self.experts[n].sees)
        return [n for n in self.names if n in out]

    # --- running --------------------------------------------------------------------------------------
    def prepare(self, streams: Mapping[str, Stream], prefix: KVPrefix | None = None, split_rows: bool = False,
                ) -> CallPlan:
        """Check ``streams`` against ``prefix`` and build what a call needs besides the tokens: the mask, the
        positions and their RoPE tables. It reads only the streams' metadata (valid, segment, position ids,
        lengths, dtype), so one plan serves every call whose streams share it (the sampling steps).
        ``split_rows``: attention per stream over only the keys it sees (:meth:`AttentionPlan.split_rows`;
        reads the mask on the host, so eager inference only)."""
        names = [n for n in self.names if n in streams]
        if len(names) != len(streams):
            raise KeyError(f"streams for unknown experts: {sorted(set(streams) - set(self.names))}")
        have = set(prefix.experts if prefix else ()) | set(names)
        for n in names:
            missing = [k for k in self.experts[n].sees if k not in have]
            if missing:
                raise ValueError(f"expert '{n}' sees {missing}, which neither run now nor are in the prefix")
        if prefix is not None:
            late = [p for p in prefix.experts for n in names if self.names.index(p) > self.names.index(n)]
            if late:
                raise ValueError(f"prefix holds {late}, which come after the experts being run")

        ref = streams[names[0]].tokens
        batch, device = ref.shape[0], ref.device
        next_pos = prefix.next_position if prefix is not None else torch.zeros(batch, dtype=torch.long, device=device)
        metas, positions = [], []
        for n in names:
            s = streams[n]
            pos, next_pos = self._positions(n, s, next_pos)
            positions.append(pos)
            metas.append(self._meta(n, s))
        q_meta = TokenMeta.cat(metas)
        k_meta = TokenMeta.cat([prefix.meta, q_meta]) if prefix is not None else q_meta
        offset = prefix.length if prefix is not None else 0
        lengths = tuple(streams[n].tokens.shape[1] for n in names)
        if split_rows:
            attention = self._split_attention(q_meta, k_meta, offset, lengths)
        else:
            attention = AttentionPlan.build(self.config.attention_backend, self.rules.to(device), q_meta, k_meta,
                                            offset)
        cos, sin = self.rope(torch.cat(positions, dim=2), ref.dtype)
        return CallPlan(tuple(names), lengths, attention, cos.split(lengths, dim=1), sin.split(lengths, dim=1),
                        k_meta, next_pos, prefix.experts if prefix is not None else ())

    def _split_attention(self, q: TokenMeta, k: TokenMeta, offset: int, lengths: tuple[int, ...]) -> AttentionPlan:
        """The split plan (:meth:`AttentionPlan.split_rows`) of the mask over ``q`` and ``k``, reused while
        they repeat: the mask is a function of the metadata alone, and the agent's prefix repeats it whenever
        the prompt's length does (building and analysing its ~980² mask cost ~7 ms a tick on the demo
        policy; comparing the metadata, microseconds). Keeps :data:`SPLIT_PLANS_KEPT`, one per shape."""
        key = (offset, k.length, *lengths)
        kept = self._split_plans.pop(key, None)
        if kept is None or not (kept[0].equals(q) and kept[1].equals(k)):
            plan = AttentionPlan.build(self.config.attention_backend, self.rules.to(q.expert.device), q, k, offset)
            kept = (q, k, plan.split_rows(lengths))
        self._split_plans[key] = kept  # last used last: the first one is the one to drop
        if len(self._split_plans) > SPLIT_PLANS_KEPT:
            del self._split_plans[next(iter(self._split_plans))]
        return kept[2]

    def forward(self, streams: Mapping[str, Stream], prefix: KVPrefix | None = None,
                keep_kv: bool = False, plan: CallPlan | None = None, split_rows: bool = False) -> MoTOutput:
        """Run the experts in ``streams`` jointly over ``prefix``; returns each one's final hidden states.
        ``plan``: :meth:`prepare`'s result for streams with this call's metadata and this prefix (built here
        when None, with ``split_rows``)."""
        if plan is None:
            plan = self.prepare(streams, prefix, split_rows)
        names, lengths = plan.names, plan.lengths
        hidden = {n: streams[n].tokens for n in names}
        keys, values = [], []
        for li in range(self.num_layers):
            qs, ks, vs = [], [], []
            for i, n in enumerate(names):
                layer = self.experts[n].layers[li]
                q, k, v = self._maybe_ckpt(n, layer.qkv, hidden[n])
                qs.append(apply_rope(q, plan.cos[i], plan.sin[i]))
                ks.append(apply_rope(k, plan.cos[i], plan.sin[i]))
                vs.append(v)
            k_all = torch.cat(([prefix.keys[li]] if prefix is not None else []) + ks, dim=2)
            v_all = torch.cat(([prefix.values[li]] if prefix is not None else []) + vs, dim=2)
            if keep_kv:
                keys.append(k_all)
                values.append(v_all)
            attn = plan.attention(torch.cat(qs, dim=2), k_all, v_all).split(lengths, dim=2)
            for i, n in enumerate(names):
                expert = self.experts[n]
                x = self._maybe_ckpt(n, expert.layers[li].finish, hidden[n], attn[i])
                hidden[n] = expert.post_layer(li, x, streams[n])
        out = {n: self.experts[n].norm(hidden[n]) for n in names}
        new_prefix = None
        if keep_kv:
            new_prefix = KVPrefix(tuple(keys), tuple(values), plan.k_meta, plan.next_position,
                                  plan.prefix_experts + names)
        return MoTOutput(out, new_prefix)

    def _maybe_ckpt(self, name: str, fn, *args):
        if self.experts[name].config.gradient_checkpointing and torch.is_grad_enabled():
            return checkpoint(fn, *args, use_reentrant=False)
        return fn(*args)

    def _meta(self, name: str, s: Stream) -> TokenMeta:
        b, n = s.valid.shape
        device = s.valid.device
        idx = self.names.index(name)
        order = repeat(torch.arange(n, device=device), "n -> b n", b=b)
        segment = s.segment if s.segment is not None else torch.zeros(b, n, dtype=torch.long, device=device)
        expert = torch.full((b, n), idx, dtype=torch.long, device=device)
        return TokenMeta(expert, order, segment.long(), s.valid.bool())

    def _positions(self, name: str, s: Stream, next_pos: Tensor) -> tuple[Tensor, Tensor]:
        """(3, B, N) ids for stream ``s`` and the next free 1-D id after it."""
        b, n = s.valid.shape
        expert = self.experts[name]
        if expert.position_rule == "own":
            if s.position_ids is None:
                raise ValueError(f"expert '{name}' has position_rule 'own' but its embed gave no position_ids")
            pos = s.position_ids.long()
            masked = torch.where(s.valid.unsqueeze(0), pos, torch.full_like(pos, -1))
            return pos, torch.maximum(next_pos, masked.amax(dim=(0, 2)) + 1)
        ids = next_pos[:, None] + torch.arange(n, device=s.valid.device)[None, :]
        return repeat(ids, "b n -> three b n", three=3), next_pos + n
