import pytest

from pycrush.templates import TemplateError, placeholders, render, substitute


def test_placeholders_and_literal_dollar():
    assert placeholders("a ${x} b ${y_2} $$ ${x}") == {"x", "y_2"}
    assert substitute("v ${x} $$", {"x": 7.8e9}) == "v 7800000000.0 $"


def test_missing_and_unused_values_are_errors(tmp_path):
    (tmp_path / "a.lmp").write_text("pair_coeff * * ${modulus} ${friction}\n")
    (tmp_path / "b.lmp").write_text("timestep ${dt}\n")
    out = render(["a", "b"], {"modulus": 1.0, "friction": 0.5, "dt": 1e-7}, tmp_path)
    assert "pair_coeff * * 1.0 0.5" in out and "timestep 1e-07" in out
    with pytest.raises(TemplateError, match=r"a\.lmp: placeholder \$\{friction\} has no value"):
        render(["a"], {"modulus": 1.0}, tmp_path)
    with pytest.raises(TemplateError, match="value 'gravity' is used by no template"):
        render(["a", "b"], {"modulus": 1.0, "friction": 0.5, "dt": 1e-7, "gravity": 9.8}, tmp_path)
    with pytest.raises(TemplateError, match="c.lmp not found"):
        render(["c"], {}, tmp_path)


def test_shipped_templates_render_with_a_config(root):
    from pycrush.config import load_config
    from pycrush.protocol.oedometer import OedometerTest
    test = OedometerTest(load_config(root / "inputs" / "small.toml"), "unused",
                         session_factory=lambda *a: None, progress=False)
    rendered = test.render_all()
    assert "hertz/material" in rendered["system"] or "wall/gran/region" in rendered["system"]
    for text in rendered.values():
        assert "${" not in text


def test_user_template_folder_with_a_typo_is_refused(root, tmp_path):
    import shutil
    from pycrush.config import config_from_dict
    from pycrush.protocol.oedometer import OedometerTest
    for f in (root / "templates").glob("*.lmp"):
        shutil.copy(f, tmp_path / f.name)
    text = (tmp_path / "contact.lmp").read_text().replace("${friction}", "${fricton}")
    (tmp_path / "contact.lmp").write_text(text)
    cfg = config_from_dict({"run": {"templates": str(tmp_path)}})
    test = OedometerTest(cfg, "unused", session_factory=lambda *a: None, progress=False)
    with pytest.raises(TemplateError, match=r"fricton"):
        test.render_all()
