"""deploy/semnav.service: the keys the runtime relies on, StartLimit* in [Unit], systemd-analyze."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from semnav.config.schema import RecordingConfig

UNIT = Path(__file__).resolve().parents[2] / "deploy" / "semnav.service"
ANALYZE = shutil.which("systemd-analyze")


def parse_unit(text: str) -> dict[str, list[tuple[str, str]]]:
    """Sections -> [(key, value)] in order; keys may repeat (Environment=, SystemCallFilter=)."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = line[1:-1]
            sections.setdefault(current, [])
            continue
        assert current is not None, f"key outside a section: {line!r}"
        key, sep, value = line.partition("=")
        assert sep, f"not a key=value line: {line!r}"
        sections[current].append((key.strip(), value.strip()))
    return sections


def values(section: list[tuple[str, str]], key: str) -> list[str]:
    return [v for k, v in section if k == key]


def test_start_limits_are_in_unit_and_nowhere_else() -> None:
    unit = parse_unit(UNIT.read_text())
    assert values(unit["Unit"], "StartLimitIntervalSec") == ["60"]
    assert values(unit["Unit"], "StartLimitBurst") == ["5"]
    for name, section in unit.items():
        if name != "Unit":
            assert not [k for k, _ in section if k.startswith("StartLimit")], f"StartLimit* in [{name}]"


def test_service_keys_the_runtime_relies_on() -> None:
    svc = dict(parse_unit(UNIT.read_text())["Service"])
    expected = {
        "Type": "notify",
        "NotifyAccess": "main",
        "WatchdogSec": "2",  # RELIABILITY #10; the runtime pings every 1 s
        "Restart": "on-failure",
        "KillSignal": "SIGTERM",
        "NoNewPrivileges": "yes",
        "ProtectSystem": "strict",
        "ProtectHome": "yes",
        "PrivateTmp": "yes",
    }
    assert {k: svc.get(k) for k in expected} == expected
    assert re.fullmatch(r"/\S+/semnav run --config /\S+\.yaml", svc["ExecStart"])
    assert float(svc["TimeoutStopSec"]) >= 2.0  # the runtime's own stop budget (RELIABILITY #15)
    # The recordings directory is writable despite ProtectSystem=strict.
    recordings = f"{svc['WorkingDirectory']}/{RecordingConfig().directory}"
    assert recordings in svc["ReadWritePaths"].split()
    assert "semnav/recordings" in svc["StateDirectory"].split()


def _verify(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    # verify checks that ExecStart's binary exists: point it at a stand-in executable.
    stub = tmp_path / "semnav"
    stub.write_text("#!/bin/sh\nexit 0\n")
    stub.chmod(0o755)
    unit = tmp_path / "semnav.service"
    unit.write_text(text.replace("/opt/semnav/.venv/bin/semnav", str(stub)))
    assert str(stub) in unit.read_text()
    return subprocess.run(
        [str(ANALYZE), "verify", str(unit)], capture_output=True, text=True, timeout=60, check=False
    )


@pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed on this machine")
def test_systemd_analyze_verify_is_clean(tmp_path: Path) -> None:
    result = _verify(tmp_path, UNIT.read_text())
    output = result.stdout + result.stderr
    print(
        f"\nsystemd-analyze verify (ExecStart pointed at a stub): rc={result.returncode}, output={output!r}"
    )
    assert result.returncode == 0, output
    assert not re.search(r"Unknown (key|section)|ignoring|Invalid|Failed", output), output


@pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed on this machine")
def test_verify_flags_start_limits_misplaced_under_service(tmp_path: Path) -> None:
    """The negative control: the pitfall is caught (verify still exits 0, so read its output)."""
    text = UNIT.read_text().replace("StartLimitIntervalSec=60\n", "")
    text = text.replace("[Service]\n", "[Service]\nStartLimitIntervalSec=60\n")
    output = _verify(tmp_path, text)
    assert (
        "Unknown key 'StartLimitIntervalSec' in section [Service], ignoring" in output.stdout + output.stderr
    )
    assert output.returncode == 0  # ...which is why the parser test above exists


@pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed on this machine")
def test_security_exposure_is_low(tmp_path: Path) -> None:
    unit = tmp_path / "semnav.service"
    unit.write_text(UNIT.read_text())
    result = subprocess.run(
        [str(ANALYZE), "security", "--offline=yes", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    m = re.search(r"Overall exposure level for semnav\.service: ([0-9.]+)", result.stdout + result.stderr)
    if m is None:
        pytest.skip(f"this systemd-analyze has no offline security report: {result.stderr.strip()[:200]}")
    print(f"\nsystemd-analyze security: exposure {m.group(1)} (0 = locked down, 10 = unprotected)")
    assert float(m.group(1)) <= 3.0
