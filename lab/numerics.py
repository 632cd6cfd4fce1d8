"""Pinned numerics: the same floating-point code paths, and so the same rows, on every x86-64 CPU
with AVX2 and FMA (x86-64-v3: Intel since Haswell, AMD since Zen).

Torch, MKL, OpenBLAS and NumPy each pick kernels for the CPU they find (AVX-512 here, AVX2 there,
Intel's or AMD's branch), and those kernels add in different orders. A run's rows then differ from
one machine to the next after a few updates. Importing this module, before torch and NumPy, pins
every such choice through the environment variables the libraries read when they load:

- ``ATEN_CPU_CAPABILITY=avx2``: torch's own kernels use their AVX2 build, also on AVX-512 CPUs;
- ``MKL_CBWR=COMPATIBLE``: MKL (torch's matrix products) runs its one SSE2 path without the
  approximate rcpps/rsqrtps instructions, which MKL documents as reproducible on Intel and AMD;
- ``OPENBLAS_CORETYPE=Nehalem``: OpenBLAS (NumPy's matrix products) uses its SSE4.2 kernels, which
  run on every CPU NumPy 2 runs on (NumPy itself requires x86-64-v2);
- ``NPY_DISABLE_CPU_FEATURES``: NumPy's AVX-512 loops are turned off where the CPU has them, so
  NumPy runs its AVX2 loops everywhere;
- ``NUMBA_CPU_NAME=haswell`` and no extra ``NUMBA_CPU_FEATURES``: numba compiles the project's own
  kernels (``lab.kernels``) for one target, the same instructions on every CPU;
- one thread in OpenMP, MKL and OpenBLAS (each run is one single-threaded process anyway).

The pinning alone does not give the same rows on Intel and AMD: MKL's products and its vector math
(torch's ``exp``, ``log``, ``sqrt``) still round differently across vendors. So the networks'
products and those functions are computed by ``lab.kernels`` instead, and no MKL routine is left in
a run's path (docs/design.md).

glibc's libm (``math.cos`` in CartPole, ``log`` in NumPy's Gumbel draws) picks its FMA variants on
every CPU with AVX2 and FMA, which is why the promise is for x86-64-v3.

A CPU without AVX2 or FMA cannot run the pinned paths (torch's AVX2 kernels, numba's haswell
code would end in an illegal instruction): ``check`` names what it lacks, and every command refuses
it in one line at start-up.

``PINNED_NUMERICS=0`` in the environment turns the pinning off: each library then uses the fastest
path for this CPU (docs/speed.md measures the cost). Subprocesses and Ray workers inherit the settings
through ``ENVIRONMENT``; ``state()`` reports what the libraries actually chose, for each run's JSON.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
from pathlib import Path

THREADS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_DYNAMIC": "FALSE"}
NUMPY_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"  # NumPy 2's AVX-512 dispatch targets


def cpu_flags() -> set[str]:
    """The CPU's feature flags as Linux reports them (empty where /proc/cpuinfo is missing)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_model() -> str:
    """The CPU's name, with its family and model numbers (a VM's name alone can be generic)."""
    try:
        fields = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        if "model name" in fields:
            return f"{fields['model name']} (family {fields.get('cpu family')}, model {fields.get('model')})"
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown CPU"


def requested() -> bool:
    """Whether pinning is on: everywhere unless ``PINNED_NUMERICS=0``."""
    return os.environ.get("PINNED_NUMERICS", "1") != "0"


def pinned_environment() -> dict[str, str]:
    """The environment variables that pin the code paths (empty when pinning is off)."""
    if not requested():
        return {}
    settings = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "COMPATIBLE", "OPENBLAS_CORETYPE": "Nehalem",
                "NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": ""}
    if "avx512f" in cpu_flags():  # NumPy refuses to disable what the CPU does not have
        settings["NPY_DISABLE_CPU_FEATURES"] = NUMPY_AVX512
    return settings


ENVIRONMENT = {**THREADS, **pinned_environment(), "PINNED_NUMERICS": "1" if requested() else "0"}
LATE = [name for name in ("torch", "numpy") if name in sys.modules]  # loaded before the pinning
os.environ.update(ENVIRONMENT)  # over any outside value: a pinned run is pinned whatever the caller set


def _mkl_branch() -> str:
    """MKL's CNR branch as MKL reports it (torch links MKL statically; the symbol is its own)."""
    import torch

    names = {0: "OFF", 1: "OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3", 7: "SSE4_1",
             8: "SSE4_2", 9: "AVX", 10: "AVX2", 12: "AVX512"}
    try:
        lib = ctypes.CDLL(str(Path(torch.__file__).parent / "lib" / "libtorch_cpu.so"))
        get = lib.mkl_serv_cbwr_get
    except (OSError, AttributeError):
        return "unknown"
    get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
    branch = get(1)  # MKL_CBWR_BRANCH
    return names.get(branch, str(branch))


def _openblas_core() -> str:
    """The kernel set NumPy's OpenBLAS runs, as OpenBLAS reports it."""
    import numpy

    libs = glob.glob(str(Path(numpy.__file__).parent.parent / "numpy.libs" / "libscipy_openblas*.so"))
    try:
        get = ctypes.CDLL(libs[0]).scipy_openblas_get_corename64_
    except (IndexError, OSError, AttributeError):
        return "unknown"
    get.restype = ctypes.c_char_p
    return get().decode()


def state() -> dict:
    """What this process runs with: the CPU, the settings, and the code paths the libraries chose."""
    import numpy
    import torch
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    flags = cpu_flags()
    return {
        "pinned": requested(),
        "settings": {name: os.environ.get(name) for name in sorted(ENVIRONMENT)},
        "cpu": cpu_model(),
        "cpu_flags": sorted(flags & {"sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl"}),
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "mkl_branch": _mkl_branch(),
        "openblas_core": _openblas_core(),
        "numpy_simd": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)],
        "loaded_before_pinning": LATE,
        "numpy": numpy.__version__,
    }


NEEDED = ("avx2", "fma")  # what the pinned paths run: torch's AVX2 kernels, numba's haswell target


def missing_features(flags: set[str]) -> list[str]:
    """Which of ``NEEDED`` a CPU with ``flags`` lacks (none when its flags are unknown, empty)."""
    return [flag for flag in NEEDED if flags and flag not in flags]


def check() -> str | None:
    """Why the pinning cannot or did not take effect, or None when it did (or is off)."""
    if not requested():
        return None
    missing = missing_features(cpu_flags())
    if missing:
        return (f"this CPU ({cpu_model()}) lacks {' and '.join(f.upper() for f in missing)}, which the "
                "pinned code paths run (x86-64-v3: torch's AVX2 kernels, numba's haswell target); on it "
                "they would end in an illegal instruction")
    if LATE:
        return (f"{' and '.join(LATE)} were imported before lab, so their code paths are not "
                "pinned; import lab first")
    now = state()
    if "avx2" in cpu_flags() and now["torch_capability"] != "AVX2":
        return f"torch runs its {now['torch_capability']} kernels, not AVX2"
    if now["mkl_branch"] not in ("COMPATIBLE", "unknown"):
        return f"MKL runs its {now['mkl_branch']} branch, not COMPATIBLE"
    if now["openblas_core"] not in ("Nehalem", "unknown"):
        return f"OpenBLAS runs its {now['openblas_core']} kernels, not Nehalem"
    return None
