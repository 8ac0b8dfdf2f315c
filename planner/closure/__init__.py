"""Wrench space: primitive wrenches and friction cones (``wrenches``), the fixed cone
(``cone``), bases and their margins (``bases``), the paper's sufficient test (``sufficient``),
the exact test and minimum friction (``exact``), the classic oracles (``classic``),
certificates (``certificates``), the n-th finger query (``nth_finger``) and the Ferrari-Canny
quality (``quality``).

Imports nothing from ``planner.geometry`` or ``planner.pipeline``.
"""
