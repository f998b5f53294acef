"""Overture's HTTP API: :func:`service.api.app.create_app` builds it from a Settings."""
