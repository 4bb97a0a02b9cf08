"""The weight policies, registered once: what each takes, how it is built and labelled.

A weight policy turns the state into the weight alpha on J1 of the scalarised cost
``alpha J1 + (1 - alpha) J2`` (the plain ones of :mod:`formulations.weights`) or decides
a sampling instant itself (the solving ones of :mod:`benchmarks.policies.solving`). Every
place that accepts, checks, builds or names a policy (the command line, the suite configs,
the case, the stored results, the report) reads :data:`POLICIES`; none lists the kinds or
their options itself. A new policy is one :class:`PolicyKind` added here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from benchmarks.policies.solving import (
    LexicographicWeight,
    SolvingPolicy,
    StabilizingWeight,
)
from formulations.errors import ConfigError
from formulations.weights import FixedWeight, LogisticWeight, WeightPolicy

Policy = WeightPolicy | SolvingPolicy

PARAMETER_MEANING = {
    "alpha": "the fixed weight on J1, in (0, 1)",
    "beta": "the logistic slope, > 0",
    "eps": "the relative relaxation of J1*, > 0",
    "slack": "the relative relaxation of the value bound, in [0, 1)",
}
"""Every policy option, with what it means (the command line's and the errors' wording)."""
POLICY_PARAMETERS = tuple(PARAMETER_MEANING)


@dataclass(frozen=True)
class PolicyKind:
    """One weight policy: its ``name`` (the ``kind`` of a config, ``--policy`` of the
    command line), the options it takes (``required`` ones have no neutral default; the
    optional ones have their ``defaults``; every other option is refused), how it is
    built from them and whether it decides the instant itself (``solving``).

    ``shown`` are the options every label carries; an optional option not in it appears in
    a label only when it differs from its default. ``gloss`` says what the policy is in
    one line, in the form of its label with a letter for each option's value (the report
    prints it beside the weightings it names)."""

    name: str
    build: Callable[[Mapping[str, float]], Policy]
    required: tuple[str, ...] = ()
    defaults: Mapping[str, float] = field(default_factory=dict)
    shown: tuple[str, ...] = ()
    solving: bool = False
    gloss: str = ""

    @property
    def takes(self) -> tuple[str, ...]:
        return (*self.required, *self.defaults)

    def _labelled(self, options: Mapping[str, float | None]) -> list[tuple[str, float]]:
        out = []
        for option in self.takes:
            value = options.get(option)
            if value is None or (isinstance(value, float) and math.isnan(value)):
                continue
            if option in self.shown or value != self.defaults.get(option):
                out.append((option, float(value)))
        return out

    def label(self, options: Mapping[str, float | None]) -> str:
        """The run key's spelling: ``fixed(alpha=0.5)``, ``stabilizing(beta=10,slack=0.05)``."""
        inner = ",".join(f"{k}={v:g}" for k, v in self._labelled(options))
        return f"{self.name}({inner})"

    def short_label(self, options: Mapping[str, float | None]) -> str:
        """The report's spelling: ``fixed 0.5``, ``stabilizing 10 slack 0.05`` (the shown
        options by value, the others by name and value)."""
        parts = [f"{v:g}" if k in self.shown else f"{k} {v:g}" for k, v in self._labelled(options)]
        return " ".join([self.name, *parts])


def _stabilizing(options: Mapping[str, float]) -> Policy:
    LogisticWeight(options["beta"])  # validates beta as the logistic policy does
    return StabilizingWeight(options["beta"], slack=options["slack"])


POLICIES: dict[str, PolicyKind] = {
    p.name: p
    for p in (
        PolicyKind("fixed", lambda o: FixedWeight(o["alpha"]), required=("alpha",),
                   shown=("alpha",), gloss="fixed A: the weight alpha = A on J1 at every step"),
        PolicyKind("logistic", lambda o: LogisticWeight(o["beta"]), required=("beta",),
                   shown=("beta",),
                   gloss="logistic B: the paper's alpha = 1 / (1 + exp(-B Er)) of the path "
                         "error Er, near 1 far from the path"),
        PolicyKind("stabilizing", _stabilizing, required=("beta",), defaults={"slack": 0.0},
                   shown=("beta",), solving=True,
                   gloss="stabilizing B slack S: the alpha closest to logistic B's whose "
                         "optimal value stays below the previous weight's cost of the "
                         "shifted previous plan (eq. 22), that bound relaxed by the share S "
                         "(0 where the label shows no slack)"),
        PolicyKind("lexicographic", lambda o: LexicographicWeight(eps_rel=o["eps"]),
                   defaults={"eps": 0.05}, shown=("eps",), solving=True,
                   gloss="lexicographic E: J1 minimised first, then J2 with J1 held within "
                         "the share E above its minimum"),
    )
}  # fmt: skip
"""Every weight policy by name, in the order the command line and the report list them."""
POLICY_KINDS = tuple(POLICIES)
PLAIN_POLICIES = tuple(k for k, p in POLICIES.items() if not p.solving)
SOLVING_POLICIES = tuple(k for k, p in POLICIES.items() if p.solving)


def policy_kind(kind: str) -> PolicyKind:
    """The registered policy ``kind``, or a ConfigError naming the known ones."""
    if kind not in POLICIES:
        raise ConfigError(f"policy: expected one of {', '.join(POLICY_KINDS)}, got {kind!r}")
    return POLICIES[kind]


def resolve_policy_options(
    kind: str, given: Mapping[str, float | None], name: Callable[[str], str] = str,
    policy: str | None = None, spell: Callable[[str], str] | None = None,
) -> dict[str, float]:  # fmt: skip
    """The options of weight policy ``kind`` from ``given`` (None: not given): every
    required one present, the optional ones defaulted, no option another policy takes.

    ``name`` names the field of a message (``--alpha``, ``config: policies[0].alpha``),
    ``spell`` an option in the list of those the policy takes (default: ``name``), and
    ``policy`` the policy (default ``policy KIND``). Raises ConfigError.
    """
    spec = policy_kind(kind)
    where = policy or f"policy {kind}"
    takes = ", ".join((spell or name)(o) for o in spec.takes) or "no options"
    for option, value in given.items():
        if value is not None and option not in spec.takes:
            raise ConfigError(f"{name(option)}: does not apply to {where} (it takes {takes})")
    out: dict[str, float] = {}
    for option in spec.required:
        value = given.get(option)
        if value is None:
            raise ConfigError(
                f"{name(option)}: required with {where} ({PARAMETER_MEANING[option]})"
            )
        out[option] = value
    for option, default in spec.defaults.items():
        value = given.get(option)
        out[option] = default if value is None else value
    return out
