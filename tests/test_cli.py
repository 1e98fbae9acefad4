from o3d_building.cli import main


def test_sample_summary(capsys):
    assert main(["sample", "gable"]) == 0
    out = capsys.readouterr().out
    assert "gable building" in out and "7 faces" in out


def test_sample_listing(capsys):
    assert main(["sample"]) == 0
    assert "airborne_gable" in capsys.readouterr().out
