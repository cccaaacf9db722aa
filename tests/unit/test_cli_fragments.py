"""`pycrush fragments` (README): the table and the figure, without LAMMPS."""
from pycrush.cli import main


def test_fragments_table_and_plot(tmp_path, capsys):
    png = tmp_path / "f.png"
    assert main(["fragments", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    # the study's four configurations with their exact solid fractions (docs: 0.3633 ... 0.6456)
    for name, phi in (("apollonian-4", "0.36326"), ("apollonian-9", "0.46175"),
                      ("apollonian-21", "0.57925"), ("apollonian-45", "0.64564")):
        line = next(l for l in out.splitlines() if l.startswith(name))
        assert phi in line
    # Delta of 4 equal pieces: log10(4) / 3 decades
    assert next(l for l in out.splitlines() if l.startswith("apollonian-4")).endswith("0.20069")
    assert png.stat().st_size > 20_000


def test_fragments_expanded_with_a_user_pattern(tmp_path, capsys):
    pattern = tmp_path / "two.csv"
    pattern.write_text("x,y,z,r\n0.5,0,0,0.5\n-0.5,0,0,0.5\n")
    png = tmp_path / "e.png"
    assert main(["fragments", "--expanded", "--plot", str(png), "--pattern", str(pattern)]) == 0
    line = next(l for l in capsys.readouterr().out.splitlines() if l.startswith("two"))
    # two half-radius spheres fill 2 x 1/8 of the parent: phi = 0.25, s = 4^(1/3)
    assert "0.25000" in line and "1.58740" in line
    assert png.is_file()


def test_fragments_bad_pattern_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,r\n0,0,0,2\n0.1,0,0,0.1\n")
    assert main(["fragments", "--pattern", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "inside the parent" in err
