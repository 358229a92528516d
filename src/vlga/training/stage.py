"""A training stage: what it optimises (loss weights) and what it trains (parameter patterns), kept together
and checked together, because an inconsistent pair stalls DDP (a trainable parameter that gets no gradient)."""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field

from vlga.config import ConfigError
from vlga.policy import VLGAPolicy


@dataclass
class Stage:
    """loss_weights: ``<expert>.<loss>`` -> weight, 0 = off (geometry stage: ``geometry.pointmap: 1.0``);
    trainable: fnmatch patterns over ``<expert>.<parameter path>`` names (``geometry.*``); frozen: patterns
    excepted from ``trainable`` (parts no active loss reaches on the stage's data); every other parameter is
    frozen, and an expert's declared ``frozen_parts`` never train."""

    loss_weights: dict[str, float] = field(default_factory=dict)
    trainable: list[str] = field(default_factory=list)
    frozen: list[str] = field(default_factory=list)

    @property
    def active(self) -> dict[str, float]:
        return {k: w for k, w in self.loss_weights.items() if w}

    def apply(self, policy: VLGAPolicy, where: str = "model.stage") -> None:
        """Set ``requires_grad`` on ``policy``'s parameters, refusing with one line a pattern that matches
        nothing, an unknown or inactive-only objective, an active loss whose expert trains nothing, and a
        trainable expert that no active loss reaches."""
        experts = policy.experts
        known = {f"{n}.{loss}" for n, e in experts.items() for loss in e.loss_names}
        unknown = sorted(set(self.loss_weights) - known)
        if unknown:
            raise ConfigError(f"{where}.loss_weights: unknown loss '{unknown[0]}' (known: {', '.join(sorted(known))})")
        if not self.active:
            raise ConfigError(f"{where}.loss_weights: no loss has a non-zero weight")
        fixed = tuple(f"{n}.{part}." for n, e in experts.items() for part in e.frozen_parts)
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
