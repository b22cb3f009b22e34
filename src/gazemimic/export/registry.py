"""What the `register`, `promote` and `pull-model` code share: the registered model of a scenario
(`gazemimic-<scenario>`), its champion/challenger aliases, and the metric a version is promoted on.

`gazemimic.export.register` registers exported models and moves the aliases, `gazemimic.export.promote`
moves the champion by hand, `gazemimic.export.pull` fetches a version by alias. The MLflow plumbing they
need (the URI override, credential-free URIs) is `gazemimic.tracking`'s.
"""

from __future__ import annotations

REGISTERED_MODEL_PREFIX = "gazemimic-"
MODEL_ARTIFACT = "model"  # the logged model's name inside its run
CARD_IN_MODEL = "extra_files/model.json"  # where mlflow puts the card inside the logged model
EPS = 1e-12  # float slack for the min_gain comparison (0.61 - 0.60 >= 0.01)
ALIASES = ("champion", "challenger")


def registered_model_name(scenario: str) -> str:
    return f"{REGISTERED_MODEL_PREFIX}{scenario}"


def metric_value(metrics: dict, key: str) -> float | None:
    """metrics.json[key] (dotted for nested keys; a {mean, sd} entry gives its mean) or None."""
    value: object = metrics
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    if isinstance(value, dict):
        value = value.get("mean")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return None if number != number else number


def tag_value(value) -> str:
    return "" if value is None else (f"{value:.6g}" if isinstance(value, float) else str(value))


def versions(client, name: str) -> list:
    from mlflow.exceptions import MlflowException

    try:
        return list(client.search_model_versions(f"name='{name}'"))
    except MlflowException:
        return []


def alias_version(client, name: str, alias: str):
    from mlflow.exceptions import MlflowException

    try:
        return client.get_model_version_by_alias(name, alias)
    except MlflowException:
        return None


def recorded(mv, key: str) -> float | None:
    """A version's recorded value of the promote metric (its `promote.<key>` tag), or None."""
    try:
        return float(mv.tags.get(f"promote.{key}", ""))
    except (TypeError, ValueError):
        return None


def aliases(client, name: str) -> dict[str, str | None]:
    found = {a: alias_version(client, name, a) for a in ALIASES}
    return {a: (str(mv.version) if mv is not None else None) for a, mv in found.items()}
