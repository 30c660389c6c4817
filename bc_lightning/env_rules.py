"""The environment's rules under the paper's protocol, in one place (SPEC section 1).

Every lockstep environment, dataset protocol and Algorithm-1 condition takes its sticky-action
probability, life-loss rule and step cap from an :class:`EnvRules`; their defaults are
:data:`PAPER_RULES`, and :mod:`bc_lightning.paper` compares runs against the same object.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from bc_lightning.field_checks import FieldValueError, require_float, require_int


@dataclass(frozen=True)
class EnvRules:
    """How an episode is played and cut.

    ``sticky_p``: the probability that the previous *taken* action is taken again instead of the
    selected one (0 disables sticky actions). ``terminal_on_life_loss``: an episode ends at the
    first life lost. ``max_steps``: the cap on recorded agent steps per episode.
    """

    sticky_p: float = 0.25
    terminal_on_life_loss: bool = True
    max_steps: int = 27_000

    def __post_init__(self) -> None:
        require_float("sticky_p", self.sticky_p, 0.0, 1.0, hi_open=True, hint=" (the paper's 0.25)")
        if not isinstance(self.terminal_on_life_loss, (bool, np.bool_)):
            raise FieldValueError("terminal_on_life_loss", self.terminal_on_life_loss, "true or false")
        require_int("max_steps", self.max_steps, 1, hint=" (recorded steps per episode; the paper caps at 27,000)")

    def as_dict(self) -> dict:
        return asdict(self)


#: The paper's rules: sticky actions p = 0.25, terminal on life loss, 27,000 steps at most.
PAPER_RULES = EnvRules()


def sticky_action(selected: int, previous: int, rng: np.random.Generator, sticky_p: float) -> tuple[int, bool]:
    """The sticky-action rule, the one place it is coded: ``(taken, repeated)``.

    With probability ``sticky_p`` the previous *taken* action (``previous``; -1 before the
    first) is taken again instead of ``selected``. ``rng`` draws once per step that has a previous
    action, whatever ``sticky_p`` is, so a trajectory's stream of draws never depends on it.
    """
    if previous >= 0 and rng.random() < sticky_p:
        return int(previous), True
    return int(selected), False
