"""Training: cross-validation splits, class-balancing augmentation and the Lightning fold loop."""
