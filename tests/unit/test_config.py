"""Configuration validation: every bad input gives a one-line error naming the key."""
import re

import pytest

from pycrush.config import ConfigError, config_from_dict, load_config, to_toml
import tomllib


def test_shipped_inputs_load(root):
    for name in ("small.toml", "paper.toml"):
        cfg = load_config(root / "inputs" / name)
        assert cfg.specimen.void_ratio == 0.63
    paper = load_config(root / "inputs" / "paper.toml")
    s, m, c = paper.specimen, paper.material, paper.compression
    assert (s.cylinder_diameter_mm, s.height_mm) == (60.0, 15.0)
    assert (s.particle_diameter_min_mm, s.particle_diameter_max_mm) == (2.5, 5.0)
    assert m.shear_modulus == 3.0e9 and m.poisson_ratio == 0.3 and m.friction == 0.577
    assert m.density_kg_m3 == 2650.0 and m.youngs_modulus == pytest.approx(7.8e9)
    assert paper.consolidation.stress == 1e5
    assert c.plate_speed == 0.01 and c.displacement == pytest.approx(3.75e-3)
    assert c.snapshot_interval == pytest.approx(0.375e-3)


@pytest.mark.parametrize("data, message", [
    ({"specimen": {"diameter": 5.0}}, r"\[specimen\]\.diameter: unknown key"),
    ({"specimens": {}}, r"\[specimens\]: unknown section"),
    ({"specimen": {"particle_diameter_min_mm": -1.0}}, r"\[specimen\]\.particle_diameter_min_mm = -1.0: must be a float in \(0"),
    ({"specimen": {"particle_diameter_min_mm": 6.0}}, r"particle_diameter_min_mm = 6: must be <= \[specimen\]\.particle_diameter_max_mm"),
    ({"specimen": {"void_ratio": 0.2}}, r"\[specimen\]\.void_ratio = 0.2: must be a float in \(0.35, 2\]"),
    ({"specimen": {"void_ratio": "high"}}, r"\[specimen\]\.void_ratio = 'high'"),
    ({"specimen": {"growth_steps": 1.5}}, r"\[specimen\]\.growth_steps = 1.5: must be an int"),
    ({"material": {"poisson_ratio": 0.5}}, r"\[material\]\.poisson_ratio = 0.5: must be a float in \[0, 0.5\)"),
    ({"numerics": {"timestep_safety": 1.5}}, r"\[numerics\]\.timestep_safety = 1.5: must be a float in \(0, 1\]"),
    ({"specimen": {"size_distribution": "weibull"}}, r"size_distribution = 'weibull': must be one of 'uniform_number'"),
    ({"specimen": {"height_mm": 6.0}}, r"\[specimen\]\.height_mm = 6: must be >= 2 x"),
    ({"compression": {"displacement_mm": 14.0}}, r"\[compression\]\.displacement_mm = 14: must be <"),
    ({"compression": {"checkpoint_interval_mm": 0.375}}, r"\[compression\]\.checkpoint_interval_mm = 0.375: must be 0 \(checkpoints at snapshots only\) or < snapshot_interval_mm = 0.375"),
    ({"specimen": {"growth_start_fraction": 0.9}}, r"growth_start_fraction = 0.9: .*solid fraction"),
    ({"run": {"seed": True}}, r"\[run\]\.seed = True"),
    ({"compression": {"plate_speed_m_s": 1.0}}, r"\[compression\]\.plate_speed_m_s = 1: inertial number .* must be <= 0\.123 m/s"),
    # mass scaling x100 slows the response like a 10x faster plate: the same guard refuses it
    ({"numerics": {"density_scaling": 100.0}, "compression": {"plate_speed_m_s": 0.02}},
     r"plate_speed_m_s = 0.02: inertial number .* with \[numerics\]\.density_scaling = 100; must be <= 0\.0123 m/s"),
    ({"numerics": {"density_scaling": 0.5}}, r"\[numerics\]\.density_scaling = 0.5: must be a float in \[1, 10000\]"),
    ({"numerics": {"contact_law": "hooke"}}, r"\[numerics\]\.contact_law = 'hooke': must be one of 'hertz/material', 'hertz/history'"),
    ({"numerics": {"omp_threads": 0}}, r"\[numerics\]\.omp_threads = 0: must be an int in \[1, 256\]"),
    ({"run": {"preset": "fastest"}}, r"\[run\]\.preset = 'fastest': must be one of '', 'fast'"),
    ({"breakage": {"hold_timestep_factor": 5.0}}, r"\[breakage\]\.hold_timestep_factor = 5.0: must be a float in \(0, 4\]"),
    # a longer hold step is only stable with the masses that follow the contacts' stiffness
    ({"breakage": {"hold_timestep_factor": 2.0, "hold_stable_omega_dt": 0.0}},
     r"\[breakage\]\.hold_timestep_factor = 2: above 1 it needs hold_mass_scaling = true and hold_stable_omega_dt > 0"),
    ({"breakage": {"hold_timestep_factor": 1.5, "hold_mass_scaling": False}},
     r"\[breakage\]\.hold_timestep_factor = 1.5: above 1 it needs"),
])
def test_bad_inputs_name_the_key(data, message):
    with pytest.raises(ConfigError, match=message) as exc:
        config_from_dict(data)
    assert "\n" not in str(exc.value)


def test_unreadable_and_invalid_toml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[specimen\nheight_mm = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_resolved_config_round_trips(root):
    cfg = load_config(root / "inputs" / "small.toml")
    again = config_from_dict(tomllib.loads(to_toml(cfg)))
    assert again.as_dict() == cfg.as_dict()


def test_preset_fills_defaults_but_never_a_users_key():
    from pycrush.config import PRESETS
    fast = config_from_dict({"run": {"preset": "fast"}})
    for section, values in PRESETS["fast"].items():
        for key, value in values.items():
            assert getattr(getattr(fast, section), key) == value
    assert fast.as_dict() != config_from_dict({}).as_dict()
    mine = config_from_dict({"run": {"preset": "fast"}, "numerics": {"contact_law": "hertz/material"}})
    assert mine.numerics.contact_law == "hertz/material"
    # the override is not silent: a note names the key, the file's value and the preset's
    assert mine.notes[0] == ("preset 'fast': [numerics].contact_law = 'hertz/material' from the "
                             "file overrides the preset's 'hertz/history'")
    # the preset's own time step is noted as inaccurate before breakage (measured; see docs)
    assert [n for n in fast.notes if "overrides" in n] == []
    assert any("timestep_safety = 0.5 is above 0.35" in n for n in fast.notes)
    # the written config reloads to the same values (preset + explicit keys agree)
    assert config_from_dict(tomllib.loads(to_toml(fast))).as_dict() == fast.as_dict()


def test_simulation_density_is_scaled():
    cfg = config_from_dict({"numerics": {"density_scaling": 4.0}, "compression": {"plate_speed_m_s": 0.001}})
    assert cfg.simulation_density == 4.0 * cfg.material.density_kg_m3


def test_an_inaccurate_time_step_is_noted():
    assert config_from_dict({"numerics": {"timestep_safety": 0.35}}).notes == ()
    (note,) = config_from_dict({"numerics": {"timestep_safety": 0.5}}).notes
    assert note.startswith("[numerics].timestep_safety = 0.5 is above 0.35")


def test_relative_paths_are_read_from_the_configuration_files_folder(tmp_path, monkeypatch):
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "two.csv").write_text("x,y,z,r\n0.5,0,0,0.5\n-0.5,0,0,0.5\n")
    cfg = tmp_path / "cases" / "run.toml"
    cfg.write_text('[specimen]\nheight_mm = 15.0\n[breakage]\npattern_file = "two.csv"\n'
                   '[run]\ntemplates = "../my_templates"\n')
    monkeypatch.chdir(tmp_path)          # started from elsewhere
    c = load_config(cfg)
    assert c.breakage.pattern_file == str(tmp_path / "cases" / "two.csv")
    assert c.run.templates == str(tmp_path / "my_templates")
    # written with absolute paths, the resolved configuration reloads from any folder
    again = config_from_dict(tomllib.loads(to_toml(c)), source=str(tmp_path / "x" / "config.toml"))
    assert again.breakage.pattern_file == c.breakage.pattern_file


@pytest.mark.parametrize("text, found", [("", "found nothing"), ("[run]\nname = 'x'\n", "found [run]")])
def test_a_file_without_a_specimen_is_refused(tmp_path, text, found):
    cfg = tmp_path / "empty.toml"
    cfg.write_text(text)
    with pytest.raises(ConfigError, match=rf"no \[specimen\] table \({re.escape(found)}\)") as exc:
        load_config(cfg)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("name", ["o'brien", 'say "hi"', "back\\slash", "tab\there"])
def test_strings_with_quotes_survive_the_written_configuration(name, tmp_path):
    """The resolved config.toml must be valid TOML for any string (it is what --resume and a
    study's variants read back)."""
    cfg = config_from_dict({"run": {"name": name, "templates": str(tmp_path / name)}})
    again = config_from_dict(tomllib.loads(to_toml(cfg)))
    assert again.run.name == name and again.run.templates == str(tmp_path / name)


def test_protocol_table_selects_a_protocol_and_validates_its_keys():
    cfg = config_from_dict({"protocol": {"name": "single_grain", "grains": 12},
                            "breakage": {"enabled": True}})
    assert cfg.protocol.name == "single_grain" and cfg.protocol.params.grains == 12
    assert config_from_dict({}).protocol.name == "oedometer"
    with pytest.raises(ConfigError, match=r"\[protocol\]\.name = 'shear': must be one of 'oedometer'"):
        config_from_dict({"protocol": {"name": "shear"}})
    with pytest.raises(ConfigError, match=r"\[protocol\]\.grains = 0: must be an int in \[1, 100000\]"):
        config_from_dict({"protocol": {"name": "single_grain", "grains": 0}})
    with pytest.raises(ConfigError, match=r"\[protocol\]\.grains: unknown key; allowed keys: none$"):
        config_from_dict({"protocol": {"grains": 5}})      # the oedometer has no such key
    # round trip through the written file
    assert config_from_dict(tomllib.loads(to_toml(cfg))).as_dict() == cfg.as_dict()


@pytest.mark.parametrize("old, new", [("ramp_steps", "ramp_duration_s"), ("check_interval", "check_interval_s"),
                                      ("ramp_update_every", "ramp_update_interval_s")])
def test_step_counted_keys_are_refused_naming_their_replacement(old, new):
    with pytest.raises(ConfigError, match=rf"\[breakage\]\.{old}: no longer a key; use {new} \(simulated seconds") as exc:
        config_from_dict({"breakage": {old: 100}})
    assert "\n" not in str(exc.value)


def test_consolidation_mode_and_expansion_choices():
    assert config_from_dict({}).consolidation.mode == "isotropic"
    with pytest.raises(ConfigError, match=r"\[consolidation\]\.mode = 'triaxial': must be one of 'isotropic', 'k0'"):
        config_from_dict({"consolidation": {"mode": "triaxial"}})
    with pytest.raises(ConfigError, match=r"\[breakage\]\.expansion = 'instant': must be one of"):
        config_from_dict({"breakage": {"expansion": "instant"}})


def test_default_expansion_is_the_papers_held_one_and_fast_keeps_the_concurrent_ramp():
    # the held expansion, solved as a static problem inside LAMMPS, is the paper-faithful
    # default (docs/breakage.md); the fast preset was measured with the concurrent ramp
    assert config_from_dict({}).breakage.expansion == "static_solve"
    assert config_from_dict({"run": {"preset": "fast"}}).breakage.expansion == "concurrent"
    assert config_from_dict({"run": {"preset": "fast"},
                             "breakage": {"expansion": "quasi_static"}}).breakage.expansion == "quasi_static"


def test_breakage_keys_without_enabled_are_noted_not_silently_ignored():
    cfg = config_from_dict({"breakage": {"configuration": 9, "comminution_limit": 0.25}})
    assert not cfg.breakage.enabled
    assert any("not enabled = true: no particle will break" in n for n in cfg.notes)
    quiet = config_from_dict({"breakage": {"enabled": False, "configuration": 9}})
    assert not any("no particle will break" in n for n in quiet.notes)     # said explicitly


def test_a_saved_configuration_stays_the_same_when_pycrush_gains_a_key(root, tmp_path):
    """A run folder's config.toml written before a key existed still resumes (the key takes
    its default on both sides); a changed value, or a key this pycrush does not know, does not."""
    from pycrush.config import same_as_saved
    cfg = load_config(root / "inputs" / "small.toml")
    saved = tmp_path / "config.toml"
    text = to_toml(cfg)
    saved.write_text(text)
    assert same_as_saved(saved, cfg)
    # an older pycrush wrote no return_escaped_max (added 2026-12-19 with its default, 50)
    older = [l for l in text.splitlines() if not l.startswith("return_escaped_max")]
    assert len(older) == len(text.splitlines()) - 1
    saved.write_text("\n".join(older) + "\n")
    assert same_as_saved(saved, cfg)
    saved.write_text(text.replace("return_escaped_max = 50", "return_escaped_max = 49"))
    assert not same_as_saved(saved, cfg)
    saved.write_text(text.replace("return_escaped_max = 50", "return_escaped_max = 50\nno_such_key = 1"))
    assert not same_as_saved(saved, cfg)
    assert not same_as_saved(tmp_path / "missing.toml", cfg)
