"""`smlc-rover config write`: the package's copy of config/ written out for a deployment,
byte for byte, refusing to overwrite without --force."""

from pathlib import Path

from smlc_rover.cli import main
from smlc_rover.shipped import shipped_files

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_the_package_ships_every_file_of_config():
    assert shipped_files() == {path.name: path.read_bytes() for path in CONFIG.iterdir()}
    assert {"rover.toml", "smlc-rover.service", "ardupilot-rover.parm", "zenoh-peer.json5"} <= set(
        shipped_files()
    )


def test_config_write_writes_them_and_refuses_to_overwrite(tmp_path, capsys):
    target = tmp_path / "deploy"
    assert main(["config", "write", str(target)]) == 0
    assert {path.name: path.read_bytes() for path in target.iterdir()} == shipped_files()
    assert str(target / "rover.toml") in capsys.readouterr().out
    (target / "rover.toml").write_text("# edited\n")
    assert main(["config", "write", str(target)]) == 1
    err = capsys.readouterr().err
    assert "rover.toml" in err and "--force" in err
    assert (target / "rover.toml").read_text() == "# edited\n"  # nothing written
    assert main(["config", "write", "--force", str(target)]) == 0
    assert (target / "rover.toml").read_bytes() == (CONFIG / "rover.toml").read_bytes()
