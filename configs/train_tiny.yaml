# A few quick epochs for tests and `make demo`.
epochs: 2
batch_size: 16
eval_batch_size: 32
log_images: 2
few_steps_warning: 0  # a few steps on purpose: no warning
