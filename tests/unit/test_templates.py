import shutil

import pytest

from pycrush.config import config_from_dict, load_config
from pycrush.protocols import PROTOCOLS, make_protocol
from pycrush.templates import TemplateError, placeholders, render, substitute


def test_placeholders_and_literal_dollar():
    assert placeholders("a ${x} b ${y_2} $$ ${x}") == {"x", "y_2"}
    assert substitute("v ${x} $$", {"x": 7.8e9}) == "v 7800000000.0 $"


def test_numpy_floats_render_as_numbers():
    import numpy as np
    assert substitute("${x}", {"x": np.float64(0.25)}) == "0.25"


def test_missing_and_unused_values_are_errors(tmp_path):
    (tmp_path / "a.lmp").write_text("# a comment\npair_coeff * * ${modulus} ${friction}\n")
    (tmp_path / "b.lmp").write_text("timestep ${dt}\n")
    out = render(["a", "b"], {"modulus": 1.0, "friction": 0.5, "dt": 1e-7}, tmp_path)
    assert "pair_coeff * * 1.0 0.5" in out.text and "timestep 1e-07" in out.text
    # every command remembers its template and line
    assert list(out.commands()) == [(f"{tmp_path / 'a.lmp'}:2", "pair_coeff * * 1.0 0.5"),
                                    (f"{tmp_path / 'b.lmp'}:1", "timestep 1e-07")]
    with pytest.raises(TemplateError, match=r"a\.lmp:2: placeholder \$\{friction\} has no value"):
        render(["a"], {"modulus": 1.0}, tmp_path)
    with pytest.raises(TemplateError, match="value 'gravity' is used by no template"):
        render(["a", "b"], {"modulus": 1.0, "friction": 0.5, "dt": 1e-7, "gravity": 9.8}, tmp_path)
    with pytest.raises(TemplateError, match="c.lmp not found"):
        render(["c"], {}, tmp_path)


@pytest.mark.parametrize("config", ["small.toml", "paper.toml", "single_grain.toml"])
def test_shipped_templates_render_for_every_protocol(root, config):
    cfg = load_config(root / "inputs" / config)
    rendered = make_protocol(cfg).rendered_inputs()
    assert "system" in rendered and "reload" in rendered
    for r in rendered.values():
        assert "${" not in r.text
    for purpose in ("system", "reload"):
        text = rendered[purpose].text
        # the wall fixes act on group pc_walls, defined (every particle) before them
        assert "fix             wall_side pc_walls wall/gran/region" in text
        assert text.index("group           pc_walls union all") < text.index("fix             wall_side")


def test_every_registered_protocol_renders_with_defaults(root):
    data = {"breakage": {"enabled": True}}
    for name in PROTOCOLS:
        cfg = config_from_dict(dict(data, protocol={"name": name}))
        assert make_protocol(cfg).rendered_inputs()


def test_user_template_folder_with_a_typo_is_refused(root, tmp_path):
    for f in (root / "templates").glob("*.lmp"):
        shutil.copy(f, tmp_path / f.name)
    text = (tmp_path / "contact.lmp").read_text().replace("${friction}", "${fricton}")
    (tmp_path / "contact.lmp").write_text(text)
    cfg = config_from_dict({"run": {"templates": str(tmp_path)}})
    with pytest.raises(TemplateError, match=r"contact\.lmp:\d+: placeholder \$\{fricton\}"):
        make_protocol(cfg).rendered_inputs()
