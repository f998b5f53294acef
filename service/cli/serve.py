"""``overture serve | api | worker | migrate``: parse the arguments, hand them to
:mod:`service.runner`.

Settings come from the ``OVERTURE_*`` environment (:mod:`service.settings`); a flag given here
overrides its setting.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.settings import Settings

# service.runner and service.settings (huey, redis, SQLAlchemy, pydantic-settings) are imported
# by the handlers: building the parser for ``overture render`` must not pay for them.


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _port(text: str) -> int:
    value = _positive(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 1..65535, got {text!r}")
    return value


def _listen_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", help="address to listen on (default OVERTURE_HOST, 127.0.0.1)")
    parser.add_argument(
        "--port", type=_port, help="port to listen on (default OVERTURE_PORT, 8000)"
    )


def _workers_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=_positive,
        help="worker processes (default OVERTURE_WORKERS, else the number of cores)",
    )


def _api_processes_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--api-processes",
        dest="api_processes",
        type=_positive,
        default=1,
        help="uvicorn processes serving the API (default 1: the cores are for rendering)",
    )


def _no_migrate_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-migrate",
        dest="migrate",
        action="store_false",
        help="do not bring the job table's schema up to date first",
    )


def add_parsers(commands: argparse._SubParsersAction) -> None:
    """Add ``serve``, ``api``, ``worker`` and ``migrate`` to ``commands`` (no abbreviations;
    each parser is its namespace's ``parser``, which reports a mistake with its usage)."""
    serve = commands.add_parser(
        "serve",
        allow_abbrev=False,
        help="run the API and its worker processes (SQLite and local files by default)",
        description="Migrate the job table, then run the HTTP API and huey's consumer with "
        "process workers until SIGTERM or Ctrl-C.",
    )
    _listen_arguments(serve)
    _workers_argument(serve)
    _api_processes_argument(serve)
    serve.set_defaults(handler=_serve, parser=serve)

    api = commands.add_parser("api", help="run only the HTTP API (uvicorn)", allow_abbrev=False)
    _listen_arguments(api)
    api.add_argument(
        "--processes",
        dest="api_processes",
        type=_positive,
        default=1,
        help="uvicorn processes serving the API (default 1)",
    )
    _no_migrate_argument(api)
    api.set_defaults(handler=_api, parser=api)

    worker = commands.add_parser(
        "worker",
        help="run only the workers (huey's consumer), e.g. on another machine",
        allow_abbrev=False,
    )
    _workers_argument(worker)
    _no_migrate_argument(worker)
    worker.set_defaults(handler=_worker, parser=worker)

    migrate = commands.add_parser(
        "migrate", help="bring the job table's schema up to date", allow_abbrev=False
    )
    migrate.set_defaults(handler=_migrate, parser=migrate)


def _settings() -> Settings:
    """The settings, with logging configured: what every handler here begins with."""
    from service import runner
    from service.settings import get_settings

    runner.configure_logging()
    return get_settings()


def _serve(args: argparse.Namespace) -> int:
    from service import runner

    return runner.serve(
        _settings(),
        host=args.host,
        port=args.port,
        workers=args.workers,
        api_processes=args.api_processes,
    )


def _api(args: argparse.Namespace) -> int:
    from service import runner

    return runner.run_api(
        _settings(),
        host=args.host,
        port=args.port,
        migrate=args.migrate,
        processes=args.api_processes,
    )


def _worker(args: argparse.Namespace) -> int:
    from service import runner

    return runner.run_worker(_settings(), workers=args.workers, migrate=args.migrate)


def _migrate(args: argparse.Namespace) -> int:
    from service import runner

    revision = runner.migrate_database(_settings())
    print(f"job table at revision {revision}")
    return 0
