"""Meshes kept by the service: the durable store on disk (:mod:`~service.store.durable`) and the
in-memory cache in front of it (:mod:`~service.store.cache`). Plain Python, no web framework.
"""
