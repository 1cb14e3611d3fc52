"""The mocap-service HTTP API from Blender's Python: the standard library only (no requests)."""

from __future__ import annotations

import json
import time
import uuid
from typing import Any
from urllib.error import HTTPError, URLError
from urllib.parse import urlencode
from urllib.request import Request, urlopen

TERMINAL = ("succeeded", "failed", "dead", "cancelled")


class ApiError(Exception):
    """A failed call, with the server's ``{"error", "detail"}`` when it sent one."""

    def __init__(self, status: int, kind: str, detail: str) -> None:
        super().__init__(f"{status} {kind}: {detail}")
        self.status = status
        self.kind = kind
        self.detail = detail


def multipart(files: list[tuple[str, str, bytes]]) -> tuple[bytes, str]:
    """A multipart/form-data body of ``(field, filename, data)`` parts, and its content type."""
    boundary = uuid.uuid4().hex
    chunks: list[bytes] = []
    for field, filename, data in files:
        chunks.append(
            (
                f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"; '
                f'filename="{filename}"\r\nContent-Type: application/octet-stream\r\n\r\n'
            ).encode()
        )
        chunks += [data, b"\r\n"]
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/form-data; boundary={boundary}"


class Client:
    """Calls to one server with one key."""

    def __init__(self, url: str, key: str, timeout: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.key = key
        self.timeout = timeout

    def _call(
        self,
        method: str,
        path: str,
        *,
        params: dict[str, Any] | None = None,
        body: bytes | None = None,
        content_type: str | None = None,
    ) -> bytes:
        url = self.url + path + (f"?{urlencode(params)}" if params else "")
        headers = {"X-API-Key": self.key, "Accept": "application/json"}
        if content_type:
            headers["Content-Type"] = content_type
        request = Request(url, data=body, method=method, headers=headers)
        try:
            with urlopen(request, timeout=self.timeout) as response:
                data: bytes = response.read()
                return data
        except HTTPError as exc:
            raw = exc.read()
            try:
                error = json.loads(raw)
                raise ApiError(exc.code, error["error"], str(error["detail"])) from None
            except (ValueError, KeyError, TypeError):
                raise ApiError(exc.code, "HTTPError", raw[:200].decode(errors="replace")) from None
        except URLError as exc:
            raise ApiError(0, "Unreachable", f"{url}: {exc.reason}") from None

    def json(self, method: str, path: str, **kwargs: Any) -> Any:
        return json.loads(self._call(method, path, **kwargs))

    def search(self, bvh: bytes, *, name: str = "query.bvh", k: int = 10) -> dict[str, Any]:
        body, content_type = multipart([("file", name, bvh)])
        result: dict[str, Any] = self.json(
            "POST", "/v1/search", params={"k": k}, body=body, content_type=content_type
        )
        return result

    def clip_bvh(self, clip_id: int) -> bytes:
        return self._call("GET", f"/v1/clips/{clip_id}/bvh")

    def upload(self, files: list[tuple[str, bytes]]) -> list[str]:
        body, content_type = multipart([("files", name, data) for name, data in files])
        names: list[str] = self.json("POST", "/v1/uploads", body=body, content_type=content_type)[
            "files"
        ]
        return names

    def submit_synthesis(
        self, uploads: list[str], *, variants: int, seconds: float, seed: int
    ) -> dict[str, Any]:
        body = json.dumps(
            {"uploads": uploads, "variants": variants, "seconds": seconds, "seed": seed}
        ).encode()
        job: dict[str, Any] = self.json(
            "POST", "/v1/jobs/synthesis", body=body, content_type="application/json"
        )["job"]
        return job

    def wait(self, job_id: str, *, poll_s: float = 0.5, limit_s: float = 1800.0) -> dict[str, Any]:
        """The job once it has ended (``ApiError`` when it has not after ``limit_s``)."""
        deadline = time.monotonic() + limit_s
        while True:
            job: dict[str, Any] = self.json("GET", f"/v1/jobs/{job_id}")
            if job["status"] in TERMINAL:
                return job
            if time.monotonic() > deadline:
                raise ApiError(0, "Timeout", f"job {job_id} still {job['status']}")
            time.sleep(poll_s)

    def result_file(self, job_id: str, name: str) -> bytes:
        return self._call("GET", f"/v1/jobs/{job_id}/result", params={"file": name})
