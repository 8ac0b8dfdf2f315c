"""Space: mesh intake (``mesh``, ``bodies``), the demo objects (``objects``), contacts, snapping
and candidate generation (``contacts``), finger collisions (``collision``).

Imports nothing from ``planner.closure`` or ``planner.pipeline``.
"""
