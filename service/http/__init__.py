"""The REST face: the FastAPI app (:mod:`~service.http.app`), its routers
(:mod:`service.http.routers`), dependencies, middleware, access control and the handlers that
answer every error as problem+json. It calls the layers below (jobs, runtime, store, problems);
nothing below imports it.
"""
