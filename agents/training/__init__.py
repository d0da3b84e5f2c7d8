"""Training: encoder pre-training on simulator supervision, frozen-feature caches, behaviour
cloning of the navigators, supervised QA / EVR, and the simulator data generators."""
