"""From a trained checkpoint to a deployable model: ONNX export with a parity check and a model card
(`onnx_model`, `stage`, `model_card`), and the MLflow model registry with champion/challenger
promotion (`registry`).

Nothing is imported here: `gazemimic model-card` and `gazemimic pull-model` must not pull in torch.
"""
