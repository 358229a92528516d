"""A training stage: what it optimises (loss weights) and what it trains (parameter patterns), kept together
and checked together, because an inconsistent pair stalls DDP (a trainable parameter that gets no gradient).

Two checks: :meth:`Stage.apply` per expert, before anything runs (which experts the active losses reach through
the MoT), and :meth:`Stage.check_reached` per parameter, after the fit's first backward (what inside those
experts the losses reach on real data: G's pointmap decoder, say, has no gradient without the pointmap loss).
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field

from vlga.config import ConfigError
from vlga.policy import VLGAPolicy


@dataclass
class Stage:
    """loss_weights: ``<expert>.<loss>`` -> weight, 0 = off (geometry stage: ``geometry.pointmap: 1.0``);
    trainable: fnmatch patterns over ``<expert>.<parameter path>`` names (``geometry.*``); frozen: patterns
    excepted from ``trainable`` (parts no active loss reaches on the stage's data); frozen_readouts: experts
    trained only through the keys and values later experts attend to, with no active loss of their own, whose
    read-out side (:attr:`Expert.readout_parts`: the last layer past attention, the final norm, G's pointmap
    decoder) therefore stays frozen at any depth (Tab. 5's G without L_pmap); every other parameter is
    frozen, and an expert's declared ``frozen_parts`` never train."""

    loss_weights: dict[str, float] = field(default_factory=dict)
    trainable: list[str] = field(default_factory=list)
    frozen: list[str] = field(default_factory=list)
    frozen_readouts: list[str] = field(default_factory=list)

    @property
    def active(self) -> dict[str, float]:
        return {k: w for k, w in self.loss_weights.items() if w}

    def apply(self, policy: VLGAPolicy, where: str = "model.stage") -> None:
        """Set ``requires_grad`` on ``policy``'s parameters, refusing with one line a pattern that matches
        nothing, an unknown or inactive-only objective, an active loss whose expert trains nothing, a
        trainable expert that no active loss reaches, and a ``frozen_readouts`` entry that is no expert or has
        an active loss of its own. What the losses reach inside each expert is checked after the first
        backward (:meth:`check_reached`)."""
        experts = policy.experts
        known = {f"{n}.{loss}" for n, e in experts.items() for loss in e.loss_names}
        unknown = sorted(set(self.loss_weights) - known)
        if unknown:
            raise ConfigError(f"{where}.loss_weights: unknown loss '{unknown[0]}' (known: {', '.join(sorted(known))})")
        if not self.active:
            raise ConfigError(f"{where}.loss_weights: no loss has a non-zero weight")
        for name in self.frozen_readouts:
            if name not in experts:
                raise ConfigError(f"{where}.frozen_readouts: unknown expert '{name}' (experts: {', '.join(experts)})")
            own = [key for key in self.active if key.partition(".")[0] == name]
            if own:
                raise ConfigError(f"{where}.frozen_readouts: '{name}' has an active loss of its own ('{own[0]}'), "
                                  "which reads its read-out; leave it out or set that weight to 0")
        fixed = tuple(f"{n}.{part}." for n, e in experts.items() for part in e.frozen_parts) + tuple(
            f"{n}.{part}." for n in self.frozen_readouts for part in experts[n].readout_parts)
        hits = dict.fromkeys(self.trainable + self.frozen, 0)
        training: dict[str, str] = {}  # expert -> first pattern that trains one of its parameters
        for name, p in experts.named_parameters():
            matched = [pat for pat in self.trainable if fnmatch.fnmatchcase(name, pat)]
            excluded = [pat for pat in self.frozen if fnmatch.fnmatchcase(name, pat)]
            for pat in matched + excluded:
                hits[pat] += 1
            p.requires_grad_(bool(matched) and not excluded and not name.startswith(fixed))
            if p.requires_grad:
                training.setdefault(name.partition(".")[0], matched[0])
        unused = [pat for pat, n in hits.items() if n == 0]
        if unused:
            which = "trainable" if unused[0] in self.trainable else "frozen"
            raise ConfigError(f"{where}.{which}: pattern '{unused[0]}' matches no parameter (experts: "
                              f"{', '.join(experts)}; patterns look like 'geometry.*')")
        with_loss = {key.partition(".")[0] for key in self.active}
        for key in self.active:
            if key.partition(".")[0] not in training:
                raise ConfigError(f"{where}: loss '{key}' is active but its expert trains nothing (trainable: "
                                  f"{self.trainable}); train it or set the weight to 0")
        # A loss back-propagates into its expert and into every expert that expert sees.
        reached = set(policy.mot.closure(with_loss))
        for expert, pattern in training.items():
            if expert not in reached:
                raise ConfigError(f"{where}.trainable: '{pattern}' trains expert '{expert}', which no active loss "
                                  f"reaches (active: {', '.join(self.active)}); a parameter without a gradient "
                                  "stalls DDP")

    def check_reached(self, policy: VLGAPolicy, where: str = "model.stage") -> None:
        """After a backward of the active losses: refuse with one line the trainable parameters that got no
        gradient (``grad`` None: no active loss depends on them), naming the first few, since DDP without an
        unused-parameter search stops on them and they would never train anyway."""
        missing = [name for name, p in policy.experts.named_parameters() if p.requires_grad and p.grad is None]
        if missing:
            shown = ", ".join(f"'{n}'" for n in missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3
                                                                 else "")
            raise ConfigError(f"{where}: {len(missing)} trainable parameters got no gradient from the active losses "
                              f"({', '.join(self.active)}) on the first batch: {shown}; freeze them ({where}.frozen "
                              f"patterns, or {where}.frozen_readouts for an expert trained only through the keys "
                              "and values later experts read) or activate the loss that needs them (a parameter "
                              "without a gradient stops DDP)")
