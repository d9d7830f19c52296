"""Kernels compile once per process: a second scene of the same structure compiles nothing new.

Also with glossy query points (the BSDF-independent gather estimator: its own kernel, compiled
by the first glossy scene, reused by the next) and with the predicted schedule's launches of
many different sample counts.

Mitsuba/Dr.Jit key a kernel on the scene's structure (how many BSDF and emitter instances
and their types) and on any value baked in as a literal. `to_mitsuba` keeps the structure
small and regular and builds lights as meshes (an analytic rectangle bakes its transform),
so consecutive generated scenes reuse the compiled kernels. Runs in a fresh process with an
empty kernel cache, so a disk-cache hit cannot hide a recompilation.
"""

import json
import os
import subprocess
import sys

SCRIPT = r"""
import dataclasses, gc, json, warnings
warnings.simplefilter("ignore")
from gi_bench.generators import generate_scene, get_preset, scene_rng
from gi_bench.points import sample_query_points
from gi_bench.render.backend import load_mitsuba
from gi_bench.render.estimator import estimate_irradiance
from gi_bench.render.mitsuba_scene import to_mitsuba

mi, dr, _ = load_mitsuba()
out = []
glossy_tiny = dataclasses.replace(get_preset("tiny"), glossy=True)
# tiny/0 scenes 4-6 share a structure: 2 BSDFs, 1 area light; geometry differs. Their glossy
# variants share another (3 BSDFs: diffuse, principled, the lights' black one) and have glossy
# query points.
for preset, index in [("tiny", 4), ("tiny", 5), ("tiny", 6), (glossy_tiny, 4), (glossy_tiny, 5), (glossy_tiny, 6)]:
    scene = generate_scene(preset, 0, index)
    q = sample_query_points(scene, 500, scene_rng("tiny", 0, index, "query_points")).values
    converted = to_mitsuba(scene)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history_clear()
    est = estimate_irradiance(converted.mi_scene, q[:, :3], q[:, 3:6], target_rel_error=0.1, min_spp=16,
                              max_spp=64, seed=index)
    jit = [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    out.append({"kernels": len(jit), "compiled": sum(not k["cache_hit"] for k in jit),
                "structure": [converted.stats["bsdfs"], converted.stats["emitters"]],
                "valid": int(est.valid.sum()), "glossy": int(est.glossy.sum()),
                "spp_values": len(set(est.spp.tolist()))})
    del converted, est
    gc.collect()
print(json.dumps(out))
"""


def test_scenes_after_the_first_compile_no_kernel(tmp_path):
    env = {**os.environ, "DRJIT_CACHE_DIR": str(tmp_path / "jit-cache")}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    runs = json.loads(proc.stdout.strip().splitlines()[-1])
    for family in (runs[:3], runs[3:]):
        assert len({tuple(r["structure"]) for r in family}) == 1
        assert family[0]["compiled"] > 0, "the first scene of a structure must compile"
        for r in family[1:]:
            assert r["kernels"] > 0 and r["valid"] > 400 and r["spp_values"] > 1
            assert r["compiled"] == 0, f"{r['compiled']} of {r['kernels']} kernels recompiled for a later scene"
    assert all(r["glossy"] == 0 for r in runs[:3]) and all(r["glossy"] > 50 for r in runs[3:])
