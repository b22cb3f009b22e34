"""The robot runtime: perception -> scene features -> ONNX -> NAO head yaw.

Imports numpy, onnxruntime, qi and the standard library only — never torch, Lightning or MLflow —
so that the runtime container stays small.
"""
