"""The fast training data path changes nothing that is learned: in-memory and file-backed batches
are identical to what a per-sample DataLoader gives, in the same seeded order."""

import numpy as np
import torch
from torch.utils.data import DataLoader

from conftest import train_config
from depthnav.learn.data import DepthDataset, make_loader
from depthnav.learn.train import train


def test_batches_are_the_per_sample_loaders_in_the_same_order(tiny_dataset):
    targets = np.arange(30) * 10
    memory = DepthDataset(tiny_dataset, targets, in_memory=True)
    disk = DepthDataset(tiny_dataset, targets, in_memory=False)
    assert memory.images is not None and memory.images.shape == (30, 120, 140)

    class PerSample(torch.utils.data.Dataset):  # the old path: one image at a time, default collate
        def __len__(self):
            return 30

        def __getitem__(self, i):
            return disk[i]

    orders = []
    for epoch in range(2):
        loaders = [make_loader(d, 8, shuffle=True, generator=torch.Generator().manual_seed(epoch)) for d in (memory, disk)]
        reference = DataLoader(PerSample(), batch_size=8, shuffle=True, generator=torch.Generator().manual_seed(epoch))
        seen = []
        for (xm, ym), (xd, yd), (xr, yr) in zip(*loaders, reference, strict=True):
            assert torch.equal(ym, yr) and torch.equal(yd, yr)
            assert torch.equal(xm.isnan(), xr.isnan()) and torch.equal(xm.nan_to_num(), xr.nan_to_num())
            assert torch.equal(xd.nan_to_num(), xr.nan_to_num())
            seen += (yr // 10).tolist()
        assert sorted(seen) == list(range(30))  # every sample once per epoch
        orders.append(seen)
    assert orders[0] != orders[1]  # the order is reseeded each epoch


def test_in_memory_and_file_backed_training_learn_the_same_weights(tmp_path, tiny_dataset, tiny_val):
    runs = {}
    for budget in (4096, 0):
        out = tmp_path / f"budget{budget}"
        result = train(train_config(arch="compact", epochs=2, memory_budget_mb=budget), tiny_dataset, tiny_val,
                       out, progress=False)
        assert result.history[-1]["in_memory"] is (budget > 0)
        assert result.history[-1]["peak_rss_mib"] > 0
        runs[budget] = torch.load(out / "last.pt", weights_only=True)["model"]
    for key, value in runs[4096].items():
        assert torch.equal(value, runs[0][key]), key
