"""What several test files share, in one place (test files import from here, never from each other).

- ``cli``: running ``gi-bench`` in a subprocess (``GI``, ``gi``) and the flags of a fast ``gi-bench render``.
- ``datasets``: the synthetic dataset writer, the session's real tiny dataset, hashing and listing scene folders.
- ``scenes``: the box room as a gi-bench ``Scene`` and as a hand-authored USD file.
- ``mitsuba_scenes``: scenes built directly with ``mi.load_dict`` (furnace, light over a floor, the closed 2 m room).
- ``point_clouds``: torch scene/query point tensors for the model tests (the box room as points).
- ``analytic``: closed forms (point-to-rectangle form factor).
- ``train``: the toy training configs and checkpoint comparisons of the training tests.

The package is imported as ``helpers``: pytest puts tests/ on sys.path (rootdir-based "prepend" import mode; tests/
itself has no __init__.py), with or without pytest-xdist and from any working directory. tests/conftest.py
registers it for pytest's assertion rewriting.
"""
