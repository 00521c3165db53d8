"""Consistency distillation starts the student from the teacher's weights."""

import jax
import numpy as np
import pytest

from cplanner_jax.train import trainer


@pytest.fixture
def teacher_workdir(train_config, tmp_path):
  config = train_config.copy_and_resolve_references()
  config.planner.kind = 'diffusion'
  config.num_train_steps = 2
  config.eval_every = 2
  config.checkpoint_every = 2
  config.validation.num_scenarios = 0
  trainer.train(config, tmp_path / 'teacher')
  return tmp_path / 'teacher'


@pytest.mark.slow
def test_the_student_starts_as_the_teacher_or_names_the_field(
    train_config, teacher_workdir, tmp_path):
  from cplanner_jax.planning import checkpoint
  _, teacher_params, teacher_config = checkpoint.load_planner(teacher_workdir)
  config = train_config
  config.generative.loss = 'distill'
  config.teacher_checkpoint = str(teacher_workdir)
  # The student's time feature must be the teacher's.
  with pytest.raises(ValueError, match='schedule.time_scale=0.25'):
    trainer.Trainer(config, tmp_path / 'a')
  config.generative.schedule.time_scale = float(
      teacher_config.generative.edm.c_noise_scale)
  params = trainer.Trainer(config, tmp_path / 'b').init_state().params
  jax.tree.map(np.testing.assert_array_equal, jax.device_get(params),
               jax.device_get(teacher_params))
  # Without it the student starts fresh: its zero-initialised output layer
  # differs from the trained teacher's.
  config.init_from_teacher = False
  fresh = trainer.Trainer(config, tmp_path / 'c').init_state().params
  differ = jax.tree.leaves(jax.tree.map(
      lambda a, b: bool(np.any(np.asarray(a) != np.asarray(b))), fresh,
      jax.device_get(teacher_params)))
  assert any(differ)
