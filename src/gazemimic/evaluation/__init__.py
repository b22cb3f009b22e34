"""Evaluation: accuracy metrics and the reference predictors every model is compared against."""
