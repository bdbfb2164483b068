"""Without the consumers' extras (matplotlib, mcap, foxglove-sdk) the service and the SITL
still run, and a command that needs one says which extra installs it.

The packages are hidden from a fresh interpreter (None in sys.modules makes their import
fail as if they were not installed); everything else is the real program.
"""

import subprocess
import sys

import pytest

HIDE = "import sys; [sys.modules.__setitem__(m, None) for m in ('matplotlib', 'mcap', 'foxglove')]"


def run_hidden(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", f"{HIDE}; {code}"], capture_output=True, text=True, timeout=60
    )


def test_the_service_and_the_sitl_need_no_extra():
    proc = run_hidden(
        "import smlc_rover.service.loop, smlc_rover.rig.demo, sitl.endpoint; "
        "from smlc_rover.cli import main; sys.exit(main(['run', '--print-config']))"
    )
    assert proc.returncode == 0, proc.stderr
    proc = run_hidden("from sitl.cli import main; sys.exit(main(['--print-config']))")
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(
    "args, extra",
    [
        (["record", "--out", "x.mcap"], "record"),
        (["foxglove", "--port", "0"], "foxglove"),
        (["simulate", "--scenario", "paper-acc", "--duration", "1", "--plot", "x.png"], "plot"),
    ],
)
def test_a_command_that_needs_an_extra_names_it(args, extra, tmp_path):
    proc = run_hidden(
        f"import os; os.chdir({str(tmp_path)!r}); from smlc_rover.cli import main; sys.exit(main({args!r}))"
    )
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert f"pip install 'smlc-rover[{extra}]'" in proc.stderr
    assert "Traceback" not in proc.stderr
