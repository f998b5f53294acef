"""``overture keys create | list | revoke | webhook-secret``: API keys in the job database.

``create`` prints the key and its webhook secret as its last two lines (``key: ov_...``,
``webhook-secret: whsec_...``): they are shown this once and never again (only the key's hash
is stored).
"""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime


def add_parser(commands: argparse._SubParsersAction) -> None:
    keys = commands.add_parser(
        "keys",
        allow_abbrev=False,
        help="create, list and revoke API keys; print the webhook secret of auth off",
        description="API keys of the service, in its job database (OVERTURE_DATABASE_URL).",
    )
    keys.set_defaults(parser=keys)
    actions = keys.add_subparsers(dest="action", metavar="ACTION", required=True)
    create = actions.add_parser(
        "create", allow_abbrev=False, help="create a key; prints it and its webhook secret once"
    )
    create.add_argument("--name", required=True, help="who or what the key is for")
    create.add_argument("--admin", action="store_true", help="the key sees every job")
    create.set_defaults(handler=_create, parser=create)
    listing = actions.add_parser("list", allow_abbrev=False, help="list the keys (never them)")
    listing.set_defaults(handler=_list, parser=listing)
    revoke = actions.add_parser("revoke", allow_abbrev=False, help="revoke a key by its id")
    revoke.add_argument("id", help="the key's id, as `keys list` shows it")
    revoke.set_defaults(handler=_revoke, parser=revoke)
    secret = actions.add_parser(
        "webhook-secret",
        allow_abbrev=False,
        help="print the secret that signs webhooks of jobs made with auth off",
    )
    secret.set_defaults(handler=_webhook_secret, parser=secret)


def _store():  # type: ignore[no-untyped-def]
    from service.keys import KeyStore
    from service.runner import migrate_database
    from service.settings import get_settings
    from service.store import create_db_engine

    settings = get_settings()
    migrate_database(settings)
    return KeyStore(create_db_engine(settings.resolved_database_url))


def _time(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    return datetime.fromtimestamp(seconds, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _create(args: argparse.Namespace) -> int:
    name = args.name.strip()
    if not name or len(name) > 200:
        args.parser.error("--name must be 1..200 characters")
    store = _store()
    try:
        made = store.create(name, admin=args.admin)
    finally:
        store.engine.dispose()
    record = made.record
    print(f"id: {record.id}")
    print(f"name: {record.name}")
    print(f"admin: {'yes' if record.admin else 'no'}")
    print("Keep these two now: they are not shown again.")
    print(f"key: {made.key}")
    print(f"webhook-secret: {record.webhook_secret}")
    return 0


def _list(args: argparse.Namespace) -> int:
    store = _store()
    try:
        keys = store.list()
    finally:
        store.engine.dispose()
    print(f"{'id':<16}  {'name':<24}  admin  {'created':<20}  {'last used':<20}  revoked")
    for key in keys:
        print(
            f"{key.id:<16}  {key.name[:24]:<24}  {'yes' if key.admin else 'no':<5}  "
            f"{_time(key.created_at):<20}  {_time(key.last_used_at):<20}  "
            f"{_time(key.revoked_at)}"
        )
    return 0


def _revoke(args: argparse.Namespace) -> int:
    store = _store()
    try:
        revoked = store.revoke(args.id)
    finally:
        store.engine.dispose()
    if not revoked:
        print(f"overture keys revoke: error: no active key {args.id!r}", file=sys.stderr)
        return 2
    print(f"revoked {args.id}")
    return 0


def _webhook_secret(args: argparse.Namespace) -> int:
    from service.keys import service_webhook_secret
    from service.settings import get_settings

    settings = get_settings()
    settings.ensure_dirs()
    print(service_webhook_secret(settings))
    return 0
