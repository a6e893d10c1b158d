"""The OpenAPI document holds: schemathesis over every operation with every check, and /docs offline."""
import os
import re
import shutil
import subprocess
import sys

import pytest


def test_schemathesis_all_operations_all_checks(server, tmp_path):
    """Every operation (GET and HEAD), every check, bounded in examples and time: no failure, no 5xx."""
    pytest.importorskip("schemathesis")
    out = subprocess.run(
        [sys.executable, "-m", "schemathesis.cli", "run", server.url + "/openapi.json", "--checks", "all",
         "--phases", "examples,coverage,fuzzing", "--max-examples", "6", "--workers", "1",
         "--request-timeout", "60", "--seed", "12", "--no-color", "--suppress-health-check", "all"],
        capture_output=True, text=True, timeout=240, cwd=tmp_path,  # its cache folder goes there
        env={**os.environ, "SCHEMATHESIS_HOOKS": "", "PYTHONPATH": os.pathsep.join(sys.path)})
    summary = re.search(r"(\d+) generated, (\d+) passed", out.stdout)
    assert out.returncode == 0 and summary, out.stdout[-4000:]
    print(f"schemathesis: {summary.group(0)}")
    assert int(summary.group(1)) >= 150


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed")
def test_docs_render_offline_in_a_headless_browser(server, tmp_path):
    """Swagger UI's assets come from the server; Chromium may reach nothing but loopback."""
    out = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path}",
         "--proxy-server=http://0.0.0.0:1", "--proxy-bypass-list=127.0.0.1", "--virtual-time-budget=15000",
         "--dump-dom", server.url + "/docs"], capture_output=True, text=True, timeout=90)
    dom = out.stdout
    assert "swagger-ui" in dom and "/api/health" in dom and "opblock" in dom, out.stderr[-2000:]
