"""The validation reports of the posterior against the NumPyro oracle (docs/model.md §1.5)."""
