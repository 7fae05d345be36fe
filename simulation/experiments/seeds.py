"""Map seeds of the experiments: a seed whose generated map cannot host a run (no passage for the
robots between its start and goal) is replaced by the next of ``seed + k * MAP_SEED_STRIDE``."""

MAP_SEED_STRIDE = 10_000
MAP_SEED_TRIES = 20
