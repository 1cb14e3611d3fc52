"""The viewer tests' live server (embedded job worker, generated library), shared per session."""

from __future__ import annotations

import pytest

from tests.support.servers import LiveServer
from tests.viewer.shared import session_server


@pytest.fixture(scope="session")
def viewer_server(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> LiveServer:
    return session_server(request, tmp_path_factory)
