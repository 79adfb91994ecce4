"""Model levels: scene -> kernel arrays -> run -> RunResult, one module per level.

The levels and their integrators are registered in ``granchain.models.registry``:
chain1d (the straight chain, one axis, normal contacts), dem2d (2-D discrete elements in
rigid guides: friction, rotation) and dem-fe (2-D discrete elements in finite-element beam
guides).

This package's own module imports nothing, so that the level table below the scene
(``registry``) is importable from the scene: a level runs through ``base.simulate``.
"""
