"""Imitation training: expert demonstrations (collected or converted from HDF5) as TensorDict
memmaps, the training config, and the EATB training loop that writes a checkpoint."""
