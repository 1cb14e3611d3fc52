"""A real uvicorn server on loopback with the embedded job worker, over a generated library.

``tests/clients/`` uses the same server (one per session, see ``tests.viewer.shared``).
"""

from __future__ import annotations

import pytest

from tests.support.servers import LiveServer
from tests.viewer.shared import session_server


@pytest.fixture(scope="session")
def viewer_server(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> LiveServer:
    return session_server(request, tmp_path_factory)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "page_hash(hash): the viewer page a test opens (#search)")
