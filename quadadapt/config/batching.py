"""What the flights of one batch (one ``mujoco.batch.Batch``) may not differ in, declared once:
the batch (sim/batch.py), the sweep's validation (config/sweepfile.py) and the benchmark's
grouping read it from here."""

from __future__ import annotations

from quadadapt.config.schema import Scenario, to_plain
from quadadapt.errors import ScenarioError

# Fields (dotted paths) each flight of a batch may set for itself; everything else is shared.
PER_FLIGHT = {
    ("name",), ("description",), ("seed",), ("expect",), ("trajectory",), ("initial_state",),
    ("vehicle", "perturbation", "inertia_scale"), ("vehicle", "perturbation", "inertia_kg_m2"),
    ("vehicle", "perturbation", "mass_scale"), ("vehicle", "perturbation", "mass_kg"),
    ("controller", "kp"), ("controller", "kd"), ("controller", "k_eta"), ("controller", "alpha"),
    ("controller", "gamma1"), ("controller", "gamma2"), ("controller", "initial_estimate"),
    ("controller", "projection", "inertia_min_scale"), ("controller", "projection", "inertia_max_scale"),
    ("controller", "projection", "w1_bound"),
    ("wind",), ("events",),  # issue 11: per flight (sensors and actuation are shared; noise seeds are the seeds)
}


def shared_part(plain: dict, prefix: tuple = ()) -> dict:
    """``plain`` (a scenario as plain data) without the fields that may differ per flight."""
    out = {}
    for key, value in plain.items():
        path = (*prefix, key)
        if path in PER_FLIGHT:
            continue
        out[key] = shared_part(value, path) if isinstance(value, dict) else value
    return out


def check_batchable(scenarios: list[Scenario]) -> None:
    """Raise ScenarioError naming the first field that differs where a batch needs one value."""
    reference = shared_part(to_plain(scenarios[0]))
    for i, s in enumerate(scenarios[1:], start=1):
        other = shared_part(to_plain(s))
        if other != reference:
            field = first_difference(reference, other)
            raise ScenarioError(f"sweep: flight {i} differs from flight 0 in {field}, which one batch must share")


def first_difference(a, b, prefix: str = "") -> str:
    """The dotted path of the first field where two shared parts differ ("" where none)."""
    for key in a:
        if isinstance(a[key], dict):
            found = first_difference(a[key], b[key], f"{prefix}{key}.")
            if found:
                return found
        elif a[key] != b[key]:
            return f"{prefix}{key}"
    return ""
