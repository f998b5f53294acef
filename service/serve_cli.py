"""Placeholder until the service commands land (serve, api, worker, migrate)."""


def add_parsers(commands):
    pass
