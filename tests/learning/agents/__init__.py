"""Tests of `ppl_imitation.learning.agents`, one file per module; `lockstep.py` runs an agent
beside its
NumPy reference."""
