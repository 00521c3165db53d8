"""The grain input pipeline over the TFDS training dataset.

    loader = make_loader(builder, 'train', batch_size=per_process, seed=0)
    batch = next(loader)              # TrainingScenario [per_process] NumPy
    state = loader.get_state()        # into the checkpoint
    loader.set_state(state)           # resume at the same position

Each process reads its own shard (`process_index::process_count` of the
records), shuffled with a new permutation every epoch and repeated forever.
The position is grain's iterator state, a small JSON-able dict, so a resumed
run sees exactly the batches an uninterrupted run would have.
"""

from __future__ import annotations

from typing import Any

import grain
import jax

from cplanner_jax.train import dataset as dataset_lib


class Loader:
  """An endless iterator of `TrainingScenario [batch_size]` batches."""

  def __init__(self, iterator, like: dataset_lib.TrainingScenario,
               num_records: int):
    self._iterator = iterator
    self._like = like
    self.num_records = num_records

  def __iter__(self):
    return self

  def __next__(self) -> dataset_lib.TrainingScenario:
    return dataset_lib.from_features(next(self._iterator), self._like)

  def get_state(self) -> dict[str, Any]:
    return self._iterator.get_state()

  def set_state(self, state: dict[str, Any]) -> None:
    self._iterator.set_state(state)


def make_loader(builder: dataset_lib.ScenarioDatasetBuilder, split: str, *,
                batch_size: int, seed: int, read_threads: int = 2,
                prefetch: int = 4, process_index: int | None = None,
                process_count: int | None = None) -> Loader:
  """The shuffled, repeated, per-process batches of `split`.

  Args:
    builder: a prepared `ScenarioDatasetBuilder`.
    split: the split to read.
    batch_size: scenarios per batch on this process.
    seed: the shuffle seed (the same on every process: the shards are
      disjoint slices of one record order).
    read_threads, prefetch: grain's reader threads and buffered batches.
    process_index, process_count: default `jax.process_index()` /
      `jax.process_count()`.
  """
  process_index = (jax.process_index() if process_index is None else
                   process_index)
  process_count = (jax.process_count() if process_count is None else
                   process_count)
  source = builder.as_data_source(split)
  shard = grain.MapDataset.source(source)[process_index::process_count]
  num_records = len(shard)
  if num_records < batch_size:
    raise ValueError(
        f'training split {split!r} has {num_records} scenario(s) on process '
        f'{process_index} of {process_count}, fewer than its batch of '
        f'{batch_size} (config.batch_size / process count)')
  dataset = (shard.shuffle(seed=seed).repeat(None)
             .batch(batch_size, drop_remainder=True))
  options = grain.ReadOptions(num_threads=max(read_threads, 1),
                              prefetch_buffer_size=max(prefetch, 1))
  iterator = iter(dataset.to_iter_dataset(options))
  return Loader(iterator, builder.template, num_records)
