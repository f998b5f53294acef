"""Overture's service: HTTP API, job store, job queue, workers and the command line.

The service validates, stores, queues and serves; it never computes pixels itself (the engine
does, in the worker processes).
"""
