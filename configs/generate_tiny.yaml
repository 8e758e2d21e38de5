# A tiny dataset for tests and `make demo`: the paper's physics, few samples, small blocks.
samples: 60
seed: 0
split: train
block_size: 10
