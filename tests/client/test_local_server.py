"""The local-server helper's failure path: a clear error with the server's own words."""
import pytest

from client.local_server import LocalServer, ServerStartError, log_tail


def test_a_server_that_exits_raises_with_its_log_tail(tmp_path):
    log = tmp_path / "logs" / "server.log"
    with pytest.raises(ServerStartError, match="exited with code 2") as err:
        LocalServer(log, world="no-such-world", start_timeout=30)
    assert "unknown world 'no-such-world'" in str(err.value)
    assert log.is_file()


def test_log_tail_keeps_the_last_lines(tmp_path):
    path = tmp_path / "x.log"
    path.write_text("".join(f"line {i}\n" for i in range(100)))
    assert log_tail(path, 3) == "line 97\nline 98\nline 99"
    assert log_tail(tmp_path / "missing.log").startswith("(no log:")
