"""``mocap serve`` (the server under uvicorn) and ``mocap keys create|list|revoke``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from mocap_cli.common import console
from mocap_common.settings import DEFAULT_DATABASE_URL

if TYPE_CHECKING:
    from sqlalchemy.engine import Engine


keys_app = typer.Typer(
    help="API keys (stored hashed; a key's token is shown once).", no_args_is_help=True
)

DatabaseOption = Annotated[
    str | None,
    typer.Option("--database-url", help=f"Default: $MOCAP_DATABASE_URL or {DEFAULT_DATABASE_URL}"),
]


def serve(
    index: Annotated[
        Path | None, typer.Option(help="Index bundle (default $MOCAP_INDEX_DIR)")
    ] = None,
    host: Annotated[str, typer.Option(help="Interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535)] = 8000,
    database_url: DatabaseOption = None,
    data_dir: Annotated[Path | None, typer.Option(help="Uploads and job results")] = None,
    workers: Annotated[int, typer.Option(min=1, max=64, help="uvicorn worker processes")] = 1,
    log_level: Annotated[str, typer.Option(help="uvicorn log level")] = "info",
) -> None:
    """Run the HTTP and websocket server (and the embedded job worker)."""
    import uvicorn

    from mocap_common.settings import load_settings
    from service.app import create_app

    settings = load_settings(database_url=database_url, index_dir=index, data_dir=data_dir)
    if workers == 1:
        uvicorn.run(
            create_app(settings),
            host=host,
            port=port,
            log_level=log_level,
            timeout_graceful_shutdown=settings.shutdown_timeout_s,
        )
    else:
        import os

        os.environ.update(settings.environment())
        uvicorn.run(
            "service.app:create_app",
            factory=True,
            host=host,
            port=port,
            workers=workers,
            log_level=log_level,
            timeout_graceful_shutdown=settings.shutdown_timeout_s,
        )


def _engine(database_url: str | None) -> Engine:
    from mocap_common.settings import load_settings
    from service.app import prepare_database

    return prepare_database(load_settings(database_url=database_url).database_url)


@keys_app.command("create")
def create(
    name: Annotated[str, typer.Option(help="Who or what the key is for")],
    scope: Annotated[
        list[str] | None,
        typer.Option("--scope", help="search, ingest, jobs, admin (repeatable; default: search)"),
    ] = None,
    database_url: DatabaseOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON")] = False,
    token_file: Annotated[
        Path | None, typer.Option(help="Also write the token to this file (mode 600)")
    ] = None,
) -> None:
    """Create a key and print its token (shown only this once)."""
    from service.api_keys import create_key

    key, token = create_key(engine=_engine(database_url), name=name, scopes=scope or ["search"])
    if token_file is not None:
        token_file.parent.mkdir(parents=True, exist_ok=True)
        token_file.touch(mode=0o600)
        token_file.write_text(token + "\n")
    if as_json:
        typer.echo(json.dumps({**key.as_dict(), "token": token}))
    else:
        typer.echo(token)


@keys_app.command("list")
def list_command(
    database_url: DatabaseOption = None,
    revoked: Annotated[bool, typer.Option("--revoked", help="Include revoked keys")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON")] = False,
) -> None:
    """The keys (never their tokens)."""
    from service.api_keys import list_keys

    keys = list_keys(engine=_engine(database_url), include_revoked=revoked)
    if as_json:
        typer.echo(json.dumps([k.as_dict() for k in keys]))
        return
    table = Table("id", "prefix", "name", "scopes", "created", "last used", "revoked")
    for k in keys:
        table.add_row(
            k.id,
            k.prefix,
            k.name,
            ",".join(k.scopes),
            k.created_at.strftime("%Y-%m-%d %H:%M"),
            k.last_used_at.strftime("%Y-%m-%d %H:%M") if k.last_used_at else "",
            k.revoked_at.strftime("%Y-%m-%d %H:%M") if k.revoked_at else "",
        )
    console.print(table)


@keys_app.command("revoke")
def revoke(
    key_id: Annotated[str, typer.Argument(help="The key's id or prefix")],
    database_url: DatabaseOption = None,
) -> None:
    """Revoke a key: requests with it get 401 (within the server's key cache time, 5 s)."""
    from service.api_keys import revoke_key

    key = revoke_key(engine=_engine(database_url), key_id=key_id)
    typer.echo(f"revoked {key.id} ({key.name})")
