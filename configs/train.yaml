# depthnav train: the paper's setup, with a batch that learns at small sizes. Every key is documented in
# src/depthnav/config/train.py (TrainConfig); override any with --set key=value or the named flags.
# The paper's own run: batch_size 600 and 35 epochs (--batch-size 600), on tens of thousands of samples.
head: collision_free     # regression | best_angle | collision_free (the 51x2 head)
arch: alexnet            # alexnet (ImageNet-pretrained, 227x227) | compact (140x120, from scratch) | compact_small (compact, half the channels)
labels: perception       # perception (the paper's PiPS labels) | world
weights: imagenet        # imagenet | none | path to an AlexNet state dict
epochs: 35               # the paper's
batch_size: 64           # the paper's is 600: 4 steps an epoch on 2,000 samples, too few to learn
eval_batch_size: 256
lr: 1.0e-3               # Adam (the peak, under a schedule)
lr_schedule: constant    # constant | cosine (to 0 over the run's epochs)
warmup_steps: 0          # steps of linear warm-up to lr (0: none)
weight_decay: 0.0
neck_width: 1024         # the paper's 1024xK last layer
dropout: 0.5
freeze_backbone: false   # true: train neck + head on cached fc7 features (CPU-friendly)
tie_tolerance: 0.05      # m: distances this close to the greatest tie for the best angle
seed: 0
num_workers: 0           # DataLoader workers, only when images are read from the file
memory_budget_mb: 4096   # MiB: train + val images fit -> decompressed once into memory
device: auto             # auto | cpu | cuda (bf16 autocast on CUDA)
log_images: 4
augment: none            # sensor noise on the training images: none | kinect | kinect_heavy | noise YAML
few_steps_warning: 100   # a fresh run of fewer optimiser steps in all warns (0: never)
preprocess:
  fill: 5.0              # m given to NaN pixels
  min_std: 0.01          # m floor on the per-pixel std
  input_size: 227        # AlexNet input side
