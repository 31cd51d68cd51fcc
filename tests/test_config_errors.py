"""What the operator sees in the journal when /etc/usv-companion/config.yaml or its signing key
is wrong: one ``FILE:LINE:COL: message`` line, and the service stops before opening the link."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import zygote
from usv_companion.config import load_config_file
from usv_companion.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
MISSION = str(REPO / "missions" / "paper-case2-line.yaml")


def _write(tmp_path: Path, text: str) -> str:
    p = tmp_path / "config.yaml"
    p.write_text(text, encoding="utf-8")
    return str(p)


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("signing:\n  link_id: 3\n", ":2:3:", "'signing' needs key_file"),
        ("signing: /etc/usv-companion/signing.key\n", ":1:10:", "'signing' must be a mapping"),
        ("signing:\n  key_file: /k\n  link_id: 300\n", ":3:12:", "signing.link_id must be in"),
        ("signing:\n  key_file: ''\n", ":2:13:", "signing.key_file must be a non-empty string"),
        ("rate: 50\nrate: 20\n", ":2:1:", "duplicate"),
        ("- connect\n", ":1:1:", "a config file must be a mapping"),
        ("telemetry_timeout: -1\n", ":1:20:", "telemetry_timeout must be in"),
    ],
)
def test_config_mistakes_name_file_line_and_column(
    tmp_path: Path, text: str, where: str, message: str
) -> None:
    cfg = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config_file(cfg)
    out = str(info.value)
    assert out.startswith(cfg + where), out
    assert message in out, out


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return zygote.run(
        [sys.executable, "-m", "usv_companion.cli", "run", *args],
        cwd=str(REPO),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_the_service_stops_at_start_with_one_located_line(tmp_path: Path) -> None:
    cfg = _write(tmp_path, f"connect: udpin:127.0.0.1:0\nmission: {MISSION}\nrate: fast\n")
    res = _run("--config", cfg)
    assert res.returncode == 2
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert lines == [f"usv-companion: error: {cfg}:3:7: rate must be a number"], res.stderr


def test_a_bad_signing_key_stops_the_service_before_the_link_opens(tmp_path: Path) -> None:
    key = tmp_path / "signing.key"
    key.write_text("00" * 32 + "\n")
    cfg = _write(
        tmp_path,
        f"connect: udpin:127.0.0.1:0\nmission: {MISSION}\nsigning:\n  key_file: {key}\n",
    )
    res = _run("--config", cfg)
    assert res.returncode == 2, res.stderr
    assert f"{key}: an all-zero signing key means 'signing off'" in res.stderr
    assert "link open" not in res.stderr
