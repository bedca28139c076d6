from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()


def test_validate_tracking_refuses_an_unknown_severity(tmp_path):
    out = tmp_path / "report"
    res = runner.invoke(app, ["validate", "tracking", "--out", str(out), "--quick",
                              "--level", "extreme"])
    assert res.exit_code == 2
    assert "--level" in res.output and "Traceback" not in res.output
    assert not out.exists()
