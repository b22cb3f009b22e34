"""`gazemimic register --promote`: the explicit way to move the champion alias (to the challenger, or a
given version), recorded in models/registry.json. Inside a DVC experiment the register stage registers as
challenger at most; this is how a lab makes such a model the champion.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

from gazemimic.artifacts import REGISTRY, write_json
from gazemimic.config import Params
from gazemimic.errors import GazemimicError
from gazemimic.export.registry import (
    alias_version,
    aliases,
    recorded,
    registered_model_name,
    tag_value,
)
from gazemimic.tracking import registry_client, safe_uri

log = logging.getLogger("gazemimic.registry")


def promote(
    params: Params,
    *,
    scenarios: list[str] | None = None,
    version: str | None = None,
    models_dir: Path | None = None,
    echo: Callable[[str], None] = print,
) -> dict:
    """`gazemimic register --promote`: make a version the champion of its registered model, by hand
    (no min_gain rule: a person decided). The version is `version`, else the scenario's challenger
    (e.g. the best of a queue of DVC experiments). models_dir/registry.json, when it records this store
    and scenario, gets the new aliases and the decision (so that `dvc repro package` packages the new
    champion). Returns {scenario: {registered_model, version, was, decision}}."""
    from gazemimic import tracking

    scenarios = list(scenarios or params.scenarios)
    if version is not None and len(scenarios) != 1:
        raise GazemimicError(f"--version names one version: give one --scenario (params has {', '.join(scenarios)})")
    uri = tracking.checked_store(tracking.tracking_uri(), must_exist=True)
    client = registry_client(uri)
    out: dict = {}
    for scenario in scenarios:
        name = registered_model_name(scenario)
        target = _promotion_target(client, name, version, uri)
        champion = alias_version(client, name, "champion")
        key = target.tags.get("promote_metric") or params.registry.promote_metric
        value = recorded(target, key)
        what = f"version {target.version} ({target.tags.get('model', '?')}, {key} {tag_value(value) or 'n/a'})"
        if champion is not None and str(champion.version) == str(target.version):
            decision = f"champion stays version {target.version}: it is the champion already"
        else:
            client.set_registered_model_alias(name, "champion", str(target.version))
            was = (
                "there was none"
                if champion is None
                else (
                    f"was version {champion.version} ({champion.tags.get('model', '?')}, {key} "
                    f"{tag_value(recorded(champion, key)) or 'n/a'})"
                )
            )
            decision = f"champion -> {what}: promoted by gazemimic register --promote ({was})"
        echo(f"{name}: {decision}")
        out[scenario] = {
            "registered_model": name,
            "version": str(target.version),
            "was": str(champion.version) if champion is not None else None,
            "decision": decision,
            "run_id": target.run_id,
            "training_run_id": target.tags.get("training_run_id", ""),
        }
        if models_dir is not None:
            _record_promotion(Path(models_dir) / REGISTRY, scenario, uri, aliases(client, name), decision, echo)
    return out


def _promotion_target(client, name: str, version: str | None, uri: str):
    from mlflow.exceptions import MlflowException

    if version is None:
        target = alias_version(client, name, "challenger")
        if target is None:
            raise GazemimicError(
                f"{name}: no challenger at {safe_uri(uri)} to promote (gazemimic register first, or --version N)"
            )
        return target
    try:
        return client.get_model_version(name, str(version))
    except MlflowException:
        raise GazemimicError(f"{name}: no version {version} at {safe_uri(uri)}") from None


def _record_promotion(
    path: Path, scenario: str, uri: str, aliases: dict, decision: str, echo: Callable[[str], None]
) -> None:
    if not path.exists():
        return
    try:
        recorded = json.loads(path.read_text())
        entry = recorded["scenarios"][scenario]
    except (OSError, ValueError, KeyError, TypeError):
        echo(f"{path}: no record of {scenario} in it: left as it is")
        return
    if recorded.get("tracking_uri") != safe_uri(uri):
        echo(f"{path}: records the store {recorded.get('tracking_uri')}, not {safe_uri(uri)}: left as it is")
        return
    entry["aliases"] = aliases
    entry["decisions"] = [*entry.get("decisions", []), decision]
    write_json(path, recorded)
    echo(f"{path}: {scenario} aliases now {aliases} (dvc repro package builds the image of the new champion)")
