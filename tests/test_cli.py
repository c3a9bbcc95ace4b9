import subprocess
import sys


def test_exo_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "backend.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "ExoRehab" in out.stdout
