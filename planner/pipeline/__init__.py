"""The pipeline: :func:`plan` as a sequence of stages (``plan``), the one description of a plan
request (``params``), whole grasps (``grasp``) and heatmaps and exports (``export``). Composes
``planner.geometry`` and ``planner.closure``.
"""
