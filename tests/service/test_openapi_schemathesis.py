"""schemathesis against the published OpenAPI schema: no 5xx, every response as documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.servers import serving

CHECKS = (
    "not_a_server_error,status_code_conformance,content_type_conformance,"
    "response_schema_conformance,response_headers_conformance"
)


@pytest.mark.slow
def test_schemathesis_finds_no_server_error_and_no_schema_mismatch(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    with serving(sample_library, tmp_path, max_upload_bytes=1024 * 1024) as server:
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "schemathesis.cli",
                "run",
                f"{server.url}/openapi.json",
                "-H",
                f"X-API-Key: {server.keys['all']}",
                "--checks",
                CHECKS,
                "--max-examples",
                "25",
                # One worker: on CPython 3.11, hypothesis's ast.parse in two threads at once
                # can fail with "AST constructor recursion depth mismatch".
                "-w",
                "1",
                "--request-timeout",
                "60",
                "--seed",
                "20261212",
                "--exclude-path",
                "/v1/index/reload",
            ],
            capture_output=True,
            text=True,
            timeout=900,
            cwd=tmp_path,
        )
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
    assert "passed" in run.stdout
