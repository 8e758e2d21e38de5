"""The order in which a dataset's block statistics are merged: a fixed binary tree over the blocks.

Chan's merge (:meth:`PixelStats.merge`) is exact in real arithmetic but not associative in
floating point, so the stored statistics depend on the grouping. Merging block by block from the
left (what one writer can do) cannot be split among writers; this tree can. Node (level, index)
covers blocks ``[index * 2**level, (index + 1) * 2**level)`` cut at the block count; its statistics
are its left child's merged with its right child's, or the left child's alone when the right one
covers no block. Any writer holding every block of a node can compute that node, so shard writers
summarise their blocks as a few nodes and the client merges those: the result is bit-identical
whichever process computed which node, and in whatever order the nodes arrive. (Pairwise merging
is also the more accurate order.)
"""

from __future__ import annotations

from typing import Iterable

from depthnav.stats import PixelStats

Node = tuple[int, int, PixelStats]
"""(level, index, statistics) of one tree node."""


class StatsTree:
    """The merge tree of ``n_blocks`` blocks, filled with nodes in any order; each pair of
    siblings is merged as soon as both are present."""

    def __init__(self, n_blocks: int) -> None:
        assert n_blocks >= 1, n_blocks
        self.n_blocks = n_blocks
        self.height = (n_blocks - 1).bit_length()
        """The root's level: 0 for one block."""
        self.nodes: dict[tuple[int, int], PixelStats] = {}

    def span(self, level: int, index: int) -> tuple[int, int]:
        """The blocks [start, stop) node (level, index) covers (stop <= start: none)."""
        return index << level, min((index + 1) << level, self.n_blocks)

    def add(self, level: int, index: int, stats: PixelStats) -> None:
        """Add the statistics of node (level, index) and merge upwards as far as the siblings
        are known."""
        assert self.span(level, index)[0] < self.n_blocks and level <= self.height, (level, index)
        while level < self.height:
            sibling = index ^ 1
            start, stop = self.span(level, sibling)
            if start >= stop:  # a right sibling beyond the last block: the parent is this node
                level, index = level + 1, index >> 1
                continue
            other = self.nodes.pop((level, sibling), None)
            if other is None:
                break
            stats = other.merge(stats) if sibling < index else stats.merge(other)
            level, index = level + 1, index >> 1
        assert (level, index) not in self.nodes, f"node {(level, index)} added twice"
        self.nodes[(level, index)] = stats

    def add_all(self, nodes: Iterable[Node]) -> None:
        for level, index, stats in nodes:
            self.add(level, index, stats)

    def summary(self) -> list[Node]:
        """The nodes held (those whose sibling is not yet known), in block order."""
        return [(level, index, s) for (level, index), s in sorted(self.nodes.items(), key=lambda kv: kv[0][1] << kv[0][0])]

    def root(self) -> PixelStats:
        """The statistics of every block; every block must have been added."""
        assert list(self.nodes) == [(self.height, 0)], f"blocks missing: nodes {sorted(self.nodes)}"
        return self.nodes[(self.height, 0)]
