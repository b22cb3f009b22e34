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
    assert json.loads(capsys.readouterr().out) == {
        "model": "transformer",
        "classes": 7,
        "features": 24,
        "trainable_params": 121_263,
    }


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_model_info_counts_any_room(name: ModelName, capsys) -> None:
    """#24 §1: a room of 6 columns and 3 classes (1 person, 2 objects) gives its own count, and the
    network it counts takes that room's windows."""
    import json

    import torch

    from gazemimic.cli import main
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import PointerLayout
    from tests.conftest import REPO

    room = REPO / "tests/fixtures/rooms/smallroom.yaml"
    assert (
        main(["--params", str(REPO / "params.yaml"), "model-info", "--model", name, "--scenario", str(room), "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert (out["features"], out["classes"]) == (6, 3)
    sc = load_scenario(room)
    layout = PointerLayout.from_scenario(sc, sc.class_edges_deg) if name == "pointer" else None
    model = build_model(name, 3, n_features=6, layout=layout).eval()
    assert out["trainable_params"] == trainable_params(model)
    assert model(torch.zeros(2, 30, 6)).shape == (2, 3)
    if name != "pointer":
        assert out["trainable_params"] < trainable_params(build_model(name, 3))  # fewer inputs than 24


def test_model_info_refuses_a_column_count_out_of_range(capsys) -> None:
    from gazemimic.cli import main

    for bad in ("0", "513", "nan", "6.5"):
        with pytest.raises(SystemExit) as exc:
            main(["model-info", "--model", "lstm", "--classes", "3", "--features", bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert "Traceback" not in err and "argument --features" in err.splitlines()[-1]
