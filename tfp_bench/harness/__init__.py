"""Evaluation: the adaptive receding-horizon executor, the TorchRL session that runs one
episode, resumable multi-process evaluation runs, their records, memory traces and videos,
and the results-file schema."""
