"""The trainable parameter counts the paper reports for its Keras models."""

import pytest

from gazemimic.models import MODEL_NAMES, ModelName, build_model, trainable_params


@pytest.mark.parametrize(
    ("name", "n_classes", "expected"),
    [("lstm", 6, 41_702), ("lstm", 7, 41_735), ("transformer", 6, 121_238), ("transformer", 7, 121_263)],
)
def test_trainable_params_match_the_paper(name: ModelName, n_classes: int, expected: int) -> None:
    model = build_model(name, n_classes)
    assert trainable_params(model) == expected
    # No frozen parameters hide behind the count: the zero LSTM recurrent bias is a buffer.
    assert sum(p.numel() for p in model.parameters()) == expected


def test_model_names() -> None:
    assert MODEL_NAMES == ("lstm", "transformer", "pointer")


def test_model_info_cli_prints_json(capsys) -> None:
    import json

    from gazemimic.cli import main

    assert main(["model-info", "--model", "transformer", "--classes", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"model": "transformer", "classes": 7, "trainable_params": 121_263}
