"""Processors: pure functions over a converted dataset's tables (chaining, topological graph, pedestrians).

Each processor lives in its own subpackage or module and is imported only when used,
so importing this package costs nothing.
"""
