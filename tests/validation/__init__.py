"""Tests of the validation reports of `validation/`, one file per script."""
