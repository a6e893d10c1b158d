"""The viewer never waits in silence: a missing server is reported at once and is an error
within 15 s, --server is checked, and a world the server lacks is named with the server's reason."""
import http.server
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from client import cli
from client.cli import main as view_main
from client.local_server import LocalServer, free_port
from client.startup import Heartbeat, normalise_url, wait_for_server

ROOT = Path(__file__).resolve().parents[2]


def view(*args, cwd=ROOT) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "client.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_a_closed_port_is_reported_within_2_s_and_fails_within_15_s(tmp_path):
    port = free_port()
    t0 = time.monotonic()
    proc = view("--server", f"http://127.0.0.1:{port}", "--headless", "--out", str(tmp_path / "out"))
    try:
        first = proc.stderr.readline()
        first_s = time.monotonic() - t0
        rest = proc.stderr.read()
        rc = proc.wait(timeout=25)
    finally:
        proc.kill()
        proc.wait()
    total_s = time.monotonic() - t0
    assert f"connecting to http://127.0.0.1:{port}" in first, first
    assert first_s < 2.0, f"the first line came after {first_s:.1f} s"
    assert "attempt 1 failed (connection refused); retrying" in rest, rest
    assert rc == 2
    assert total_s < 15.0 + 1.0, f"gave up after {total_s:.1f} s (15 s plus the interpreter's start)"
    lines = rest.strip().splitlines()
    assert lines[-1].startswith("cloudforest-view: error: no cloudforest server answers at"), lines[-1]
    assert "--wait" in lines[-1] and "Traceback" not in rest


def test_wait_gives_up_after_the_given_seconds(capsys):
    t0 = time.monotonic()
    rc = view_main(["--server", f"127.0.0.1:{free_port()}", "--wait", "2", "--headless"])
    assert rc == 2 and time.monotonic() - t0 < 3.0
    err = capsys.readouterr().err
    assert "giving up after 2 s" in err and "cloudforest-view: error: no cloudforest server" in err


class _Health(http.server.BaseHTTPRequestHandler):
    answer = b'{"status": "ok", "bakes": 0}'

    def do_GET(self):  # noqa: N802 (the http.server name)
        ok = self.path == "/api/health"
        self.send_response(200 if ok else 404)
        self.send_header("Content-Type", "application/json")
        self.end_headers()
        self.wfile.write(self.answer if ok else b'{"detail": "Not Found"}')

    def log_message(self, *args):
        pass


def test_a_server_that_comes_up_during_the_wait_is_found(capsys):
    port = free_port()
    servers = []

    def serve_later():
        time.sleep(1.2)
        servers.append(http.server.HTTPServer(("127.0.0.1", port), _Health))
        servers[0].serve_forever()

    threading.Thread(target=serve_later, daemon=True).start()
    try:
        info = wait_for_server(f"http://127.0.0.1:{port}", wait=10)
    finally:
        servers[0].shutdown()
    assert info["status"] == "ok"
    err = capsys.readouterr().err
    assert "attempt 1 failed" in err and f"connected to http://127.0.0.1:{port}" in err


def test_something_other_than_a_cloudforest_server_is_named():
    class NotOurs(_Health):
        answer = b"<html>hello</html>"

    server = http.server.HTTPServer(("127.0.0.1", 0), NotOurs)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with pytest.raises(ConnectionError, match="not as a cloudforest server"):
            wait_for_server(f"http://127.0.0.1:{server.server_port}", wait=3)
    finally:
        server.shutdown()


@pytest.mark.parametrize("text,url", [
    ("http://127.0.0.1:8750", "http://127.0.0.1:8750"),
    ("http://127.0.0.1:8750/", "http://127.0.0.1:8750"),
    ("127.0.0.1:9000", "http://127.0.0.1:9000"),
    ("localhost", "http://localhost:8750"),
    ("https://forest.example.org/cf/", "https://forest.example.org/cf"),
    ("http://[::1]:8750", "http://[::1]:8750"),
])
def test_server_urls_are_normalised(text, url):
    assert normalise_url(text) == url


@pytest.mark.parametrize("text,message", [
    ("ftp://host:1", "not http or https"),
    ("ws://127.0.0.1:8750/ws", "not http or https"),
    ("http://:8750", "names no host"),
    ("http://host:99999", "port"),
    ("host:port", "port"),
    ("", "empty"),
])
def test_bad_server_urls_exit_2_with_one_line(text, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        view_main(["--server", text])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert err.strip().splitlines()[-1].startswith("cloudforest-view: error: argument --server:"), err
    assert message in err


def test_an_unknown_world_with_a_local_server_prints_the_servers_reason(tmp_path):
    proc = view("--world", "nowhere", "--headless", "--out", str(tmp_path / "out"))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    last = err.strip().splitlines()[-1]
    assert last.startswith("cloudforest-view: error: the local server exited with code 2: unknown world 'nowhere'"), err
    assert "not a built-in name" in last and "server.log" in last and "Traceback" not in err


def test_an_unknown_world_on_a_running_server_prints_the_servers_reason(tmp_path, capsys):
    with LocalServer(tmp_path / "server.log", cache=tmp_path / "cache", workers=1) as server:
        rc = view_main(["--server", server.url, "--world", "nowhere", "--headless", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"cloudforest-view: error: the server at {server.url} has no world 'nowhere': unknown world" in err, err


def test_a_heartbeat_reports_each_phase_while_it_lasts(capsys):
    with Heartbeat(every=0.1) as beat:
        beat.phase("baking", lambda: "3 assets")
        time.sleep(0.35)
        beat.done("baked")
        time.sleep(0.25)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "baking ..."
    assert sum("3 assets" in ln for ln in lines) >= 2
    assert lines[-1].startswith("baked (") and not any("3 assets" in ln for ln in lines[lines.index(lines[-1]):])


def test_the_stream_warns_when_its_attempts_keep_failing(caplog):
    from client.stream import StreamClient
    caplog.set_level("INFO", logger="cloudforest.client")
    stream = StreamClient(f"ws://127.0.0.1:{free_port()}/ws").start()
    deadline = time.time() + 10
    while time.time() < deadline and not any(r.levelname == "WARNING" for r in caplog.records):
        time.sleep(0.05)
    stream.stop()
    first = [r for r in caplog.records if "attempt 1" in r.getMessage()]
    assert first and first[0].levelname == "INFO", "one failed first try is no warning"
    assert any(r.levelname == "WARNING" and "failed, attempt 2" in r.getMessage() for r in caplog.records)


def test_the_servers_reason_is_its_error_line_or_its_exception(tmp_path):
    from client.local_server import log_reason
    log = tmp_path / "server.log"
    log.write_text("usage: cloudforest-server ...\ncloudforest-server: error: unknown world 'x': not a built-in name\n")
    assert log_reason(log) == "unknown world 'x': not a built-in name"
    log.write_text("Traceback (most recent call last):\n  File \"a.py\", line 1\nOSError: [Errno 98] Address in use\n")
    assert log_reason(log) == "OSError: [Errno 98] Address in use"
    log.write_text("INFO started\n")
    assert log_reason(log) is None and log_reason(tmp_path / "missing.log") is None


@pytest.mark.parametrize("flags, shadows, surfaces, clip", [([], True, False, True), (["--no-shadows"], False, False, True),
                                                             (["--surfaces"], True, True, True),
                                                             (["--no-clip"], True, False, False)])
def test_no_shadows_and_surfaces_flags(flags, shadows, surfaces, clip, monkeypatch):
    seen = {}
    monkeypatch.setattr(cli, "wait_for_server", lambda url, wait: None)
    monkeypatch.setattr(cli, "run", lambda args, url, out, beat: 0 if seen.setdefault("opt", cli.render_options(args)) else 1)
    assert cli.main(["--server", "127.0.0.1:9", "--headless", *flags]) == 0
    assert seen["opt"].shadows is shadows and seen["opt"].surfaces is surfaces and seen["opt"].clip_hidden is clip
    assert seen["opt"].occlusion is clip
