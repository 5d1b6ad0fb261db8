"""The tests of the project, one file per module of `ppl_imitation` (and of `validation/`)."""
