"""Parameter counts: concrete numbers for the paper and small configs, and
hand-written formulas for single layers (shapes only, via eval_shape)."""

import functools

import jax
import pytest

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models import make_planner
from cplanner_jax.models import summary


def _config(size, kind, horizon=1):
  config = planner_config.get_config(size)
  config.kind = kind
  config.action.horizon = horizon
  return config


@functools.lru_cache(maxsize=None)
def _params(size, kind, horizon=1):
  return summary.param_shapes(make_planner(_config(size, kind, horizon)))


def _linear(n_in, n_out):
  return n_in * n_out + n_out


def _layer_norm(d):
  return 2 * d


def _attention(d, d_kv=None):
  d_kv = d if d_kv is None else d_kv
  return _linear(d, d) + 2 * _linear(d_kv, d) + _linear(d, d)


def test_one_encoder_layer_by_hand():
  d, f = 256, 1024
  by_hand = (4 * (d * d + d) + (d * f + f) + (f * d + d) + 2 * (2 * d))
  assert by_hand == 789_760
  layer = _params('paper', 'consistency')['encoder']['layer_0']
  assert summary.count(layer) == by_hand
  assert summary.count(layer['attention']) == 4 * (d * d + d)


def test_encoder_and_route_encoder_by_hand():
  d, f, c = 256, 1024, 6
  embedding = _linear(c, d) + 8 * d + d + _layer_norm(d)  # + types, CLS
  layer = _attention(d) + _linear(d, f) + _linear(f, d) + 2 * _layer_norm(d)
  params = _params('paper', 'consistency')
  assert summary.count(params['encoder']) == embedding + 4 * layer

  p, w, tok, ch = 20, 64, 32, 64
  mixer = (_layer_norm(w) + _linear(p, tok) + _linear(tok, p) +
           _layer_norm(w) + _linear(w, ch) + _linear(ch, w))
  assert summary.count(params['route_encoder']['layer_0']) == mixer == 9_908
  route = _linear(3, w) + p * w + 2 * mixer + _layer_norm(w) + _linear(w, d)
  assert summary.count(params['route_encoder']) == route


@pytest.mark.parametrize('horizon', [1, 4])
def test_dit_decoder_by_hand(horizon):
  d, m, freq = 256, 1024, 256
  block = (_linear(d, 9 * d) + 2 * _attention(d) + _linear(d, m) +
           _linear(m, d))  # LayerNorms without parameters
  assert block == 1_644_032
  final = _linear(d, 2 * d) + _linear(d, d) + _linear(d, 3)
  time = _linear(freq, d) + _linear(d, d)
  actions = _linear(3, d) + horizon * d  # embedding + positions
  params = _params('paper', 'consistency', horizon)['decoder']
  assert summary.count(params['block_0']) == block
  assert summary.count(params) == time + actions + 3 * block + final


def test_baseline_heads_by_hand():
  e, d, h = 256, 256, 64
  mlp = _linear(e + d, 256) + _linear(256, 256) + _linear(256, 3)
  assert summary.count(_params('paper', 'mlp')['decoder']) == mlp
  gru = 3 * _linear(3, h) + 3 * h * h + h  # input maps, recurrent maps
  plant = _linear(e + d, h) + gru + _linear(h, 3)
  assert summary.count(_params('paper', 'plant')['decoder']) == plant


# The numbers `python -m cplanner_jax.model_summary` prints.
PAPER = {
    'consistency': (3_163_648, 38_120, 5_263_107, 8_464_875),
    'diffusion': (3_163_648, 38_120, 5_263_107, 8_464_875),
    'mlp': (3_163_648, 38_120, 197_891, 3_399_659),
    'plant': (3_163_648, 38_120, 46_147, 3_247_915),
}
SMALL = {
    'consistency': (68_096, 25_640, 241_219, 334_955),
    'mlp': (68_096, 25_640, 12_611, 106_347),
    'plant': (68_096, 25_640, 21_571, 115_307),
}


@pytest.mark.parametrize('size,kind,expected',
                         [('paper', k, v) for k, v in PAPER.items()] +
                         [('small', k, v) for k, v in SMALL.items()])
def test_totals(size, kind, expected):
  counts = summary.parameter_counts(_config(size, kind))
  assert (counts['encoder'], counts['route_encoder'], counts['decoder'],
          counts['total']) == expected


def test_consistency_and_diffusion_are_one_network():
  shapes = lambda kind: jax.tree.map(lambda a: a.shape,
                                     _params('tiny', kind))
  assert shapes('consistency') == shapes('diffusion')
