"""The posterior wing: the closed-form imitation posterior, its NumPyro oracle, the
test-oracle kit and the validation yardstick (docs/model.md). It imports nothing of the
other wings."""
