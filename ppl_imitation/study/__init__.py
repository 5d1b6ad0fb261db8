"""The study wing: the experiments' registry, running, resuming, tuning and merging them, the
findings and the sensitivity table, results, figures, the Dask-run study and the command
line (docs/protocol.md, docs/study.md). It imports the other two wings."""
