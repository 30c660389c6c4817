"""The data protocol: which trajectories a dataset holds, their start conditions and seeds."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.field_checks import require_int, require_start_mix
from bc_lightning.rollout import EpisodeSpec


def rules_from_config(cfg) -> EnvRules:
    """The :class:`EnvRules` of a config node with ``sticky_p``, ``terminal_on_life_loss`` and ``max_steps``
    (``data.protocol`` or an ``eval.<condition>``)."""
    return EnvRules(float(cfg.sticky_p), bool(cfg.terminal_on_life_loss), int(cfg.max_steps))


def derive_seed(*keys: int) -> int:
    """A 31-bit seed from integer keys, e.g. (dataset seed, trajectory index).

    31 bits because some emulator front ends silently ignore negative or wide seeds.
    """
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(1, dtype=np.uint32)[0] >> 1)


@dataclass(frozen=True)
class Protocol:
    """How trajectories are generated (SPEC sections 1 and 3).

    ``conditions`` is a cycle of ``(random_actions, share)`` pairs: trajectory ``i`` takes the
    condition at position ``i mod sum(shares)`` of the expanded cycle. The paper's
    ``[(0, 4), (75, 1), (100, 1)]`` gives 200/50/50 of 300, and any larger count (Fig. 3) keeps
    the same mix, so extending a dataset never changes its existing trajectories.
    """

    trajectories: int = 300
    conditions: tuple[tuple[int, int], ...] = ((0, 4), (75, 1), (100, 1))
    rules: EnvRules = PAPER_RULES
    seed: int = 0
    _cycle: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        require_int("trajectories", self.trajectories, 1, hint=" (the paper uses 300)")
        require_start_mix("conditions", self.conditions)
        require_int("seed", self.seed, 0)
        conds = tuple((int(m), int(s)) for m, s in self.conditions)
        object.__setattr__(self, "conditions", conds)
        object.__setattr__(self, "_cycle", tuple(m for m, s in conds for _ in range(s)))

    @classmethod
    def from_config(cls, cfg) -> Protocol:
        return cls(
            trajectories=int(cfg.trajectories),
            conditions=tuple((int(c[0]), int(c[1])) for c in cfg.conditions),
            rules=rules_from_config(cfg),
            seed=int(cfg.seed),
        )

    def random_actions(self, index: int) -> int:
        return self._cycle[index % len(self._cycle)]

    def spec(self, index: int) -> EpisodeSpec:
        return EpisodeSpec(index=index, seed=derive_seed(self.seed, index), random_actions=self.random_actions(index))

    def specs(self, n: int | None = None) -> list[EpisodeSpec]:
        return [self.spec(i) for i in range(self.trajectories if n is None else n)]

    def identity(self) -> dict:
        """Everything that changes a trajectory's content; the count is left out on purpose.

        The rules are spelled flat (``sticky_p``, ``terminal_on_life_loss``, ``max_steps``), as
        every dataset's name and manifest has recorded them since the first.
        """
        return {"conditions": [list(c) for c in self.conditions], **self.rules.as_dict(), "seed": self.seed,
                "_cycle": list(self._cycle)}

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:10]
