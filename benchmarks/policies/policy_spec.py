"""A weight policy as a value: its kind and its options, resolved and validated once.

:class:`PolicySpec` is what a case, a study or the command line holds to say which policy
a run uses; :meth:`PolicySpec.build` makes a fresh policy from it (solving policies keep
state, so every run builds its own). The options are those of :data:`POLICY_PARAMETERS`;
a spec holds the ones its kind takes, defaults filled in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from benchmarks.policies.kinds import (
    POLICIES,
    POLICY_PARAMETERS,
    Policy,
    policy_kind,
    resolve_policy_options,
)
from benchmarks.policies.solving import SolvingPolicy
from formulations.errors import ConfigError
from formulations.weights import WeightPolicy


@dataclass(frozen=True)
class PolicySpec:
    """Weight policy ``kind`` (a name of :data:`~benchmarks.policies.kinds.POLICIES`) with
    its ``params``: every required option given, the optional ones defaulted, values as
    floats; an option the kind does not take, or a value out of its range, is a
    ConfigError. Two specs are equal when their kinds and options are."""

    kind: str
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        policy_kind(self.kind)
        given: dict[str, float | None] = {}
        for option, value in self.params.items():
            if option not in POLICY_PARAMETERS:
                raise ConfigError(f"{option}: not a policy option (known: "
                                  f"{', '.join(POLICY_PARAMETERS)})")  # fmt: skip
            given[option] = value
        resolved = resolve_policy_options(self.kind, given)
        object.__setattr__(self, "params", {k: float(v) for k, v in resolved.items()})
        self.build()  # validates the values

    def __hash__(self) -> int:
        return hash(self.label)

    @classmethod
    def of(cls, kind: str, **params: float | None) -> PolicySpec:
        """``PolicySpec.of("logistic", beta=1.0)``; options given as None are left out."""
        return cls(kind, {k: v for k, v in params.items() if v is not None})

    @classmethod
    def of_value(cls, kind: str, value: float) -> PolicySpec:
        """A policy of a kind with one required option by that option's value:
        ``PolicySpec.of_value("fixed", 0.5)`` is ``fixed(alpha=0.5)``."""
        required = policy_kind(kind).required
        if len(required) != 1:
            raise ConfigError(f"policy: {kind} is not set by one value")
        return cls(kind, {required[0]: value})

    def build(self) -> Policy:
        """A fresh policy of this kind with these options."""
        return POLICIES[self.kind].build(self.params)

    def build_weight(self) -> WeightPolicy:
        """A fresh plain weight policy (alpha from the state alone); a ConfigError for a
        kind that solves the instant itself."""
        policy = self.build()
        if isinstance(policy, SolvingPolicy):
            raise ConfigError(f"policy: {self.kind} is not a plain weight policy")
        return policy

    @property
    def label(self) -> str:
        """``fixed(alpha=0.5)``, ``logistic(beta=1)``, ``stabilizing(beta=10)`` or
        ``lexicographic(eps=0.05)`` (:meth:`benchmarks.policies.kinds.PolicyKind.label`)."""
        return POLICIES[self.kind].label(self.params)

    @property
    def solving(self) -> bool:
        """True for a policy that decides the sampling instant itself."""
        return POLICIES[self.kind].solving

    def get(self, option: str) -> float | None:
        """The value of ``option`` (a name of :data:`POLICY_PARAMETERS`), None where this
        kind does not take it."""
        return self.params.get(option)

    def columns(self) -> dict[str, float | None]:
        """Every policy option by name, None for those this kind does not take (the stored
        columns ``alpha``, ``beta``, ``eps``, ``slack``)."""
        return {p: self.params.get(p) for p in POLICY_PARAMETERS}


def fixed(alpha: float) -> PolicySpec:
    """The fixed weight ``alpha`` on J1: ``fixed(alpha=...)``."""
    return PolicySpec("fixed", {"alpha": alpha})


def logistic(beta: float) -> PolicySpec:
    """The logistic weight of slope ``beta``: ``logistic(beta=...)``."""
    return PolicySpec("logistic", {"beta": beta})
