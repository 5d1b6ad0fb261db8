"""Tests of `ppl_imitation.agents`, one file per module; `lockstep.py` runs an agent beside its
NumPy reference."""
