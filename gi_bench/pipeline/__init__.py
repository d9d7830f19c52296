"""One scene end to end, and a split of them: generate → USD → points → references → views → scene folder.

`scene_folder` is the one writer of a scene folder's files, used by `generate` (procedural splits) and
`render_usd` (a user's USD stage) alike; `executors` run the per-scene tasks locally or on Dask.
"""
