"""`visualize.render_families`: one picture per registered family (the
pictures of docs/scenarios), each a PNG of the asked size (about 13 s:
twelve scenarios generated)."""

from cplanner_jax.scenarios import families
from cplanner_jax.visualize import render_families
from tests.visualize import visualize_helpers


def test_one_picture_per_family(tmp_path, capsys):
  out = tmp_path / 'scenarios'
  render_families.main(['--out', str(out), '--seed', '3'])
  written = sorted(p.name for p in out.iterdir())
  assert written == sorted(f'{family}.png' for family in families.FAMILIES)
  for family in families.FAMILIES:
    # 5 in at 110 dpi.
    assert visualize_helpers.png_size(out / f'{family}.png') == (550, 550)
  printed = capsys.readouterr().out.splitlines()
  assert len(printed) == len(families.FAMILIES)
  assert all(line.endswith(' bytes') for line in printed)
