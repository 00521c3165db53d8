"""The trainer converts each section of its config once, at the start."""

import collections

from cplanner_jax.data import datatypes
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.train import trainer


def _counting(monkeypatch, owner, name, calls):
  """Replaces classmethod `owner.name` by one that counts its calls."""
  original = getattr(owner, name).__func__

  def counted(cls, *args, **kwargs):
    calls[f'{owner.__name__}.{name}'] += 1
    return original(cls, *args, **kwargs)

  monkeypatch.setattr(owner, name, classmethod(counted))


def test_a_run_converts_the_tokenizer_and_the_padding_once(
    train_config, tmp_path, monkeypatch):
  # The tokenizer reaches the dataset, the samples and the validation, and
  # the padding the dataset and the validation split: all from the one
  # conversion in `Trainer.__init__` (a run validates, so every user is
  # reached).
  calls = collections.Counter()
  _counting(monkeypatch, TokenizerConfig, 'from_config', calls)
  _counting(monkeypatch, datatypes.PaddingConfig, 'from_section', calls)
  train_config.num_train_steps = 2
  train_config.eval_every = 2
  assert train_config.validation.num_scenarios > 0
  trainer.train(train_config, tmp_path)
  assert calls == {'TokenizerConfig.from_config': 1,
                   'PaddingConfig.from_section': 1}
