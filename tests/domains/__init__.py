"""Tests of `ppl_imitation.domains`, one file per module."""
