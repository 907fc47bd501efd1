"""swarm-gcs usability (issue 12): global options after the subcommand, helpful help and errors."""
from __future__ import annotations

import pytest

from gcs.cli import main
from gcs.parser import build_parser
from tests.unit.test_gcs_cli import free_udp_port


def test_global_options_are_accepted_after_the_subcommand_too():
    p = build_parser()
    after = p.parse_args(["status", "--listen", "127.0.0.1:1234", "--timeout", "5", "--direct"])
    assert after.listen == ("127.0.0.1", 1234) and after.timeout == 5.0 and after.direct
    assert after.retries == 3                                  # not given: the default still holds
    before = p.parse_args(["--listen", "127.0.0.1:99", "--timeout", "7", "status"])
    assert before.listen == ("127.0.0.1", 99) and before.timeout == 7.0 and not before.direct
    both = p.parse_args(["--timeout", "7", "arm", "--all", "--timeout", "9"])
    assert both.timeout == 9.0                                 # the later one wins


def test_web_keeps_its_own_listen_the_http_address():
    a = build_parser().parse_args(["--listen", "127.0.0.1:99", "web", "--listen", "127.0.0.1:8081"])
    assert a.listen == ("127.0.0.1", 99) and a.http_listen == ("127.0.0.1", 8081)


def test_inject_failure_help_documents_sysid(capsys):
    with pytest.raises(SystemExit):
        main(["inject-failure", "--help"])
    out = capsys.readouterr().out
    line = next(line for line in out.splitlines() if line.strip().startswith("--sysid"))
    assert "vehicle" in line


def test_no_vehicle_heard_suggests_starting_a_swarm(capsys):
    port = free_udp_port()
    assert main(["status", "--listen", f"127.0.0.1:{port}", "--timeout", "0.3", "--wait", "0.2"]) == 3
    assert "swarm-sitl up" in capsys.readouterr().err
