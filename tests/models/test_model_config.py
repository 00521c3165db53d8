"""The planner config: sizes, the re-export, `make_planner`'s checks, and
the summary script."""

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax import config_files
from cplanner_jax import models
from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models import ActionSpace
from cplanner_jax.models import example_observation
from cplanner_jax.models import make_planner
from cplanner_jax.models import planner as planner_lib
from cplanner_jax.tokenize import layouts
from cplanner_jax import model_summary

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_paper_size_is_the_papers_numbers():
  config = planner_config.get_config()
  assert config.kind == 'consistency' and config.size == 'paper'
  e, r, d = config.encoder, config.route, config.decoder
  assert (e.num_layers, e.width, e.num_heads, e.ffn_width, e.dropout,
          e.max_tokens) == (4, 256, 4, 1024, 0.1, -1)
  assert (r.token_hidden, r.channel_hidden) == (32, 64)
  assert (d.num_blocks, d.width, d.num_heads, d.freq_dim,
          d.max_period) == (3, 256, 4, 256, 10000.0)
  assert config.action.horizon == 1
  assert ActionSpace.from_config(config.action) == ActionSpace()


@pytest.mark.parametrize('size', planner_config.SIZES)
def test_repository_file_re_exports_the_package_config(size, monkeypatch):
  monkeypatch.chdir(ROOT)
  loaded = config_files.load(ROOT / 'configs' / 'planner.py', size)
  assert loaded.to_dict() == planner_config.get_config(size).to_dict()


# The modules whose attributes are the planner config's sizes.
SIZED_MODULES = (models.SceneEncoder, models.RouteEncoder, models.DiTDecoder,
                 models.TimestepEmbedding, models.MLPHead, models.PlanTHead,
                 models.Planner)


@pytest.mark.parametrize('module', SIZED_MODULES, ids=lambda m: m.__name__)
def test_modules_take_every_size_from_the_config(module):
  # `cplanner_jax/configs/planner.py` owns the sizes: a module default would
  # be a second copy of a number (Flax's own `parent` and `name` aside).
  defaulted = [f.name for f in dataclasses.fields(module)
               if f.name not in ('parent', 'name') and (
                   f.default is not dataclasses.MISSING or
                   f.default_factory is not dataclasses.MISSING)]
  assert defaulted == []


@pytest.mark.parametrize('kind', planner_config.KINDS)
@pytest.mark.parametrize('size', planner_config.SIZES)
def test_make_planner_passes_every_size_of_the_config(size, kind):
  config = planner_config.get_config(size)
  config.kind = kind
  planner = make_planner(config)
  for module, section in ((planner.encoder, config.encoder),
                          (planner.route_encoder, config.route)):
    assert {k: getattr(module, k) for k in section} == section.to_dict()
  assert planner.route_encoder.out_width == config.decoder.width
  if kind in ('consistency', 'diffusion'):
    assert {k: getattr(planner.decoder, k) for k in config.decoder} == (
        config.decoder.to_dict())
  elif kind == 'mlp':
    assert {k: getattr(planner.decoder, k) for k in config.mlp} == (
        config.mlp.to_dict())
  else:
    assert planner.decoder.gru_width == config.plant.gru_width
    assert planner.decoder.action_space == planner.action_space
  assert planner.action_space == ActionSpace.from_config(config.action)


def test_unknown_size_and_kind_are_errors():
  with pytest.raises(ValueError, match='unknown size'):
    planner_config.get_config('huge')
  config = planner_config.get_config('tiny')
  config.kind = 'gan'
  with pytest.raises(ValueError, match='planner.kind'):
    make_planner(config)


def test_summary_prints_every_kind(capsys):
  model_summary.main(['--size', 'tiny', '--json'])
  numbers = json.loads(capsys.readouterr().out)
  assert tuple(numbers) == planner_config.KINDS
  for kind, values in numbers.items():
    assert values['total'] == (values['encoder'] + values['route_encoder'] +
                               values['decoder'])
    assert values['flops_encode'] > 0 and values['flops_decode'] > 0
    if kind in ('consistency', 'diffusion'):
      assert values['flops_step'] > values['flops_encode']
    # A regression head reads the CLS alone, so XLA may drop the last
    # layer's work on the other tokens: the step can cost less than encode.
    assert values['flops_step'] > 0.9 * values['flops_encode']
  assert 'consistency' in model_summary._format(numbers, 'tiny')


@pytest.mark.parametrize('kind', ['consistency', 'mlp'])
def test_ego_speed_condition_is_opt_in_and_reads_the_egos_speed(kind):
  """Off (the default) the parameter tree is the paper's; on, it gains one
  Dense that adds the ego token's speed to the decoder's condition."""
  config = planner_config.get_config('tiny')
  config.kind = kind
  observation = example_observation((2,))
  types = np.zeros(observation.types.shape, np.int32)
  types[:, -1] = layouts.TokenType.EGO  # the ego's slot, the last
  observation = observation.replace(types=jnp.asarray(types))
  key = jax.random.key(0)
  assert 'ego_speed_embed' not in make_planner(config).init(
      key, observation)['params']
  config.ego_speed_condition = True
  planner = make_planner(config)
  params = planner.init(key, observation)['params']
  assert 'ego_speed_embed' in params
  # AdaLN-Zero starts the DiT at a zero output, whatever its condition:
  # move every weight off its initialisation, the Dense's bias kept at 0.
  leaves, tree = jax.tree.flatten(params)
  noise = jax.random.split(jax.random.key(1), len(leaves))
  params = jax.tree.unflatten(tree, [
      p + 0.1 * jax.random.normal(k, p.shape) for p, k in zip(leaves, noise)])
  embed = {**params['ego_speed_embed'],
           'bias': jnp.zeros_like(params['ego_speed_embed']['bias'])}
  params = {**params, 'ego_speed_embed': embed}
  without = {**params, 'ego_speed_embed': jax.tree.map(jnp.zeros_like,
                                                       embed)}

  def outputs(speed):
    tokens = np.asarray(observation.tokens).copy()
    tokens[:, -1, layouts.SPEED_COLUMN] = speed
    obs = observation.replace(tokens=jnp.asarray(tokens))
    return [np.asarray(planner.apply({'params': p}, obs))
            for p in (params, without)]

  # At speed 0 the Dense adds its bias, 0; at 0.3 (9 m/s) its kernel's
  # projection of the speed.
  np.testing.assert_allclose(*outputs(0.0), atol=1e-6)
  with_dense, without_dense = outputs(0.3)
  assert np.abs(with_dense - without_dense).max() > 1e-4


def test_a_residual_action_space_plans_relative_to_the_egos_speed():
  """`action.residual`: PlanT (the one decoder that decodes its own steps:
  its GRU composes waypoints from the residual steps) builds and runs, and
  the policy executes the same network output as a dx larger by speed x dt
  at a higher ego speed (one `choose_action` serves every kind)."""
  from cplanner_jax import generative  # pylint: disable=g-import-not-at-top
  from cplanner_jax.planning import policy as policy_lib  # pylint: disable=g-import-not-at-top
  config = planner_config.get_config('tiny')
  config.kind = 'plant'
  config.action.residual = True
  planner = make_planner(config)
  observation = example_observation((2,))
  types = np.zeros(observation.types.shape, np.int32)
  types[:, -1] = layouts.TokenType.EGO  # the ego's slot, the last
  observation = observation.replace(types=jnp.asarray(types))
  params = planner.init(jax.random.key(0), observation)['params']
  policy = policy_lib.make_policy(planner, generative.GenerativeConfig())

  def at_speed(speed):
    tokens = np.asarray(observation.tokens).copy()
    tokens[:, -1, layouts.SPEED_COLUMN] = speed / planner.tokenizer.speed_scale
    return observation.replace(tokens=jnp.asarray(tokens))

  assert np.all(np.isfinite(policy(params, at_speed(2.0),
                                   jax.random.key(1)).data))
  plan = jnp.asarray(np.random.default_rng(0).normal(0, 0.3, (2, 1, 3)),
                     jnp.float32)
  slow, fast = (np.asarray(policy_lib.choose_action(
      planner, at_speed(v), plan).data) for v in (2.0, 7.0))
  np.testing.assert_allclose(fast[:, 0] - slow[:, 0], 0.5, atol=1e-5)
  np.testing.assert_allclose(fast[:, 1:], slow[:, 1:], atol=1e-6)
