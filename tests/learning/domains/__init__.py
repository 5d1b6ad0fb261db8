"""Tests of `ppl_imitation.learning.domains`, one file per module."""
