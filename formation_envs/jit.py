"""How the compiled core is compiled: numba options, thread settings, start-up notice.

Every kernel of the package is a numba ``@njit`` function decorated through
:func:`kernel` (``cache=True``: compiled once per machine and cached on disk,
float64 arithmetic without ``fastmath``, numpy's floating-point error model:
``x / 0`` gives ``inf``/``nan`` instead of raising). Kernels read like the paper:
explicit loops over envs and robots, one line per formula.

**No allocation, no reference counting.** The kernels are compiled without
numba's runtime (``_nrt=False``): they allocate nothing (outputs and scratch
arrays are passed in; Python allocates them once) and so do not count references
to arrays. With the runtime, every array argument of every call and every array
view was counted in and out with atomic operations, which cost most of a step's
time and serialised the threads. The exceptions are a few small functions that call
LAPACK through numba (a waypoint spline, a formation's stiffness), compiled with the
runtime (``kernel(nrt=True)``) and called once per draw, never inside a loop.

**Random draws.** The procedural draw calls each env's ``numpy.random.Generator``
through its C bit generator (:func:`bitgen_address`, :func:`uniform`,
:func:`integers`): numpy's streams, without passing Generator objects (which a
parallel kernel over many envs cannot take).

**Inlined helpers.** The per-env helpers (path, formation, right-hand side, RK4, the
safeguard, the derived state, rewards, observation) are ``kernel(inline=True)``: numba
inlines them into the step and observation kernels, so a step is one compiled function
without calls that pass arrays as exploded structs (1.5x the speed of calling them; the
price is compile time, ~20 s for the step kernel). A helper with several calls of the
same inlined function gets as many copies: :func:`~formation_envs.coordination.rk4` has
one evaluation site of the right-hand side and :func:`~formation_envs.coordination.advance`
one of RK4. An inlined function takes at most 30 arguments (CPython passes more as
``*args``, which numba cannot inline).

**Threads.** The batched kernels exist in a serial and a parallel (``prange``)
version; :class:`~formation_envs.sim.FormationSim` uses the parallel one from
:data:`PARALLEL_MIN_ENVS` envs on. The parallel kernels use numba's thread pool:
its size is ``NUMBA_NUM_THREADS`` (default: the number of CPU cores) and can be
lowered at run time with ``numba.set_num_threads(n)``; the threading layer is
numba's default (``NUMBA_THREADING_LAYER``).

**Cache.** Compiled kernels are stored beside the sources (``__pycache__``) or,
where that is not writable, in numba's user cache directory; ``NUMBA_CACHE_DIR``
overrides both. :func:`formation_envs.precompile.precompile` (a module above the
simulator) fills the cache for every kernel the simulator uses (CI runs it once before the
parallel test workers start, so that they only read the cache). A first use that compiles for longer than
:data:`NOTICE_AFTER_S` prints one line to stderr.

**User functions.** User path and formation functions reach the kernels as C
function pointers, called through :func:`call_path`, :func:`call_value_gradient`
and :func:`call_hvp`, so the cached kernels serve every user function without
recompiling: numba-compiled functions are wrapped into ``numba.cfunc`` callbacks
(full speed), plain Python functions into ``ctypes`` callbacks (:func:`python_callback`;
a few µs per call, and only the serial kernels, since a callback needs the
interpreter). An exception raised in a Python callback cannot cross the compiled
code: it is recorded, the callback returns NaN, and :func:`raise_callback_error`
re-raises it once the kernel has returned.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.random._constants import fi_double as _ZIG_F
from numba.np.random._constants import ki_double as _ZIG_K
from numba.np.random._constants import wi_double as _ZIG_W
from numba.np.random._constants import ziggurat_nor_inv_r as _ZIG_INV_R
from numba.np.random._constants import ziggurat_nor_r as _ZIG_R

#: Where the package's sources lie (their digest guards the kernel cache beside them).
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
#: File beside the cached kernels holding the digest of the sources they were compiled from.
SOURCE_STAMP = "formation_envs_sources.sha256"


def sources_digest(package_dir: str = PACKAGE_DIR) -> str:
    """SHA-256 of every ``.py`` file of the package (paths and contents, sorted)."""
    digest = hashlib.sha256()
    for folder, dirs, files in sorted(os.walk(package_dir)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(folder, name)
            digest.update(os.path.relpath(path, package_dir).encode())
            with open(path, "rb") as fh:
                digest.update(fh.read())
    return digest.hexdigest()


def drop_stale_cache(package_dir: str = PACKAGE_DIR) -> bool:
    """Delete the package's cached kernels (``__pycache__/*.nbi``, ``*.nbc``) when its sources
    changed since they were cached; returns whether it did.

    numba checks a cached kernel against its own module's source file only, while the step,
    observation and draw kernels inline helpers of other modules: without this, editing (or
    pulling a change to) ``coordination.py`` would leave ``sim.py``'s cached step kernel
    running the old code. Runs once at import (a digest of the sources, about a millisecond);
    a cache that cannot be written (a read-only install) is left alone, and with
    ``NUMBA_CACHE_DIR`` set the cache is the user's to manage.
    """
    stamp = os.path.join(package_dir, "__pycache__", SOURCE_STAMP)
    digest = sources_digest(package_dir)
    try:
        with open(stamp, encoding="ascii") as fh:
            if fh.read().strip() == digest:
                return False
    except OSError:
        pass
    try:
        for folder, _, files in os.walk(package_dir):
            if os.path.basename(folder) == "__pycache__":
                for name in files:
                    if name.endswith((".nbi", ".nbc")):
                        os.remove(os.path.join(folder, name))
        os.makedirs(os.path.dirname(stamp), exist_ok=True)
        with open(stamp, "w", encoding="ascii") as fh:
            fh.write(digest + "\n")
    except OSError:
        return False
    return True


if not os.environ.get("NUMBA_CACHE_DIR"):
    drop_stale_cache()

#: Options of every kernel: cached, IEEE arithmetic (no fastmath), numpy's error model.
JIT_OPTIONS: dict[str, Any] = {"cache": True, "fastmath": False, "error_model": "numpy",
                               "_nrt": False}
#: Batch size from which the parallel (``prange``) kernels are used (measured on a 2-core
#: machine: below it thread start-up costs more than the loop; see docs/performance.md).
PARALLEL_MIN_ENVS = 256
#: A compilation that takes longer than this prints a one-line notice [s].
NOTICE_AFTER_S = 2.0


def kernel(fn: Callable | None = None, *, parallel: bool = False, inline: bool = False,
           nrt: bool = False) -> Any:
    """``numba.njit`` with :data:`JIT_OPTIONS` (``parallel=True`` enables ``prange``;
    ``inline=True`` inlines a small scalar helper into its callers at numba's level).

    ``nrt=True`` compiles with numba's runtime, for the few kernels that cannot avoid
    allocating: the procedural draw (:mod:`~formation_envs.procedural`) and the helpers it
    shares with the Python classes, because numba's ``Generator.integers`` returns its
    draw through a new array and ``np.linalg.solve`` / ``np.linalg.eigvalsh`` (the waypoint
    spline, a formation's stiffness: the same LAPACK routines numpy calls, so the same
    bits) allocate their results and workspaces. The step and observation kernels never
    use it.
    """
    options = dict(JIT_OPTIONS, parallel=parallel, _nrt=nrt)
    if inline:
        options["inline"] = "always"
    if fn is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(fn)


# ----------------------------------------------------------------------------------------------
# Start-up: compile once, say so when it takes a while
# ----------------------------------------------------------------------------------------------

_READY: set[tuple[int, tuple]] = set()


_NOTICE_DEPTH = [0]


@contextlib.contextmanager
def compile_notice(what: str = "the simulator's numba kernels") -> Iterator[None]:
    """Print one line to stderr if the enclosed block runs longer than :data:`NOTICE_AFTER_S`
    (and, then, how long it took); nested blocks print nothing of their own."""
    if _NOTICE_DEPTH[0]:
        yield
        return
    _NOTICE_DEPTH[0] += 1
    start = time.perf_counter()
    timer = threading.Timer(NOTICE_AFTER_S, lambda: print(
        f"formation_envs: compiling {what} for this machine (first use; cached afterwards) ...",
        file=sys.stderr, flush=True))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        _NOTICE_DEPTH[0] -= 1
        took = time.perf_counter() - start
        if took > NOTICE_AFTER_S:
            print(f"formation_envs: compiled in {took:.1f} s", file=sys.stderr, flush=True)


def ensure_compiled(dispatcher: Any, args: tuple) -> None:
    """Compile (or load from the cache) ``dispatcher`` for the types of ``args``, once per
    process, under :func:`compile_notice`."""
    sig = tuple(numba.typeof(a) for a in args)
    key = (id(dispatcher), sig)
    if key in _READY:
        return
    if sig not in dispatcher.overloads:
        with compile_notice():
            dispatcher.compile(sig)
    _READY.add(key)


_DOUBLE = ir.DoubleType()
_DOUBLE_PTR = _DOUBLE.as_pointer()
_I64 = ir.IntType(64)

# ----------------------------------------------------------------------------------------------
# Arithmetic as numpy and CPython round it
# ----------------------------------------------------------------------------------------------


@intrinsic
def fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """``a * b + c`` rounded once (IEEE fused multiply-add): how numpy's ``@`` (OpenBLAS's
    kernels) accumulates the products of a small matrix product, which the procedural
    draw reproduces bit for bit."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@intrinsic
def c_pow(typingctx: Any, x: Any, y: Any) -> Any:
    """C's ``pow(x, y)``, which Python's ``float ** float`` calls. Declared ``nobuiltin``:
    LLVM would otherwise rewrite ``pow(x, 2.0)`` as ``x * x``, which rounds differently
    from the C library in about one case in a thousand."""
    sig = types.float64(types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_DOUBLE, [_DOUBLE, _DOUBLE])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "pow")
        fn.attributes.add("nobuiltin")
        return builder.call(fn, args)

    return sig, codegen


# ----------------------------------------------------------------------------------------------
# Calls through C function pointers (numba-compiled user functions)
# ----------------------------------------------------------------------------------------------

#: ``void path(double s, double *out6)``: writes p0, dp0/ds, d²p0/ds² (x, y each).
PATH_SIGNATURE = types.void(types.float64, types.CPointer(types.float64))
#: ``double value_gradient(int64 m, double *x, double *grad)``: returns F, writes ∇F.
VALUE_GRADIENT_SIGNATURE = types.float64(types.int64, types.CPointer(types.float64),
                                         types.CPointer(types.float64))
#: ``void hvp(int64 m, double *x, double *v, double *out)``: writes (∇²F) v.
HVP_SIGNATURE = types.void(types.int64, types.CPointer(types.float64),
                           types.CPointer(types.float64), types.CPointer(types.float64))

_ERRORS: list[BaseException] = []


def python_callback(prototype: Any, fn: Callable[..., Any]) -> tuple[Any, int]:
    """A ``ctypes`` C callback of type ``prototype`` calling the Python ``fn``: returns
    ``(callback, address)`` (keep the callback alive). ``fn`` must not raise: it catches
    its exceptions, hands them to :func:`record_callback_error` and writes NaN."""
    callback = prototype(fn)
    return callback, ctypes.cast(callback, ctypes.c_void_p).value


def record_callback_error(exc: BaseException) -> None:
    """Keep an exception raised inside a Python callback for :func:`raise_callback_error`."""
    _ERRORS.append(exc)


def raise_callback_error() -> None:
    """Re-raise the first exception a Python callback recorded (and forget the others)."""
    if _ERRORS:
        exc = _ERRORS[0]
        _ERRORS.clear()
        raise exc


def as_array(pointer: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 array of ``shape`` over the C ``double *`` a callback received."""
    return np.ctypeslib.as_array(pointer, shape)


#: ``ctypes`` prototypes of the three callback signatures (for Python functions).
PATH_PROTOTYPE = ctypes.CFUNCTYPE(None, ctypes.c_double, ctypes.POINTER(ctypes.c_double))
VALUE_GRADIENT_PROTOTYPE = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int64,
                                            ctypes.POINTER(ctypes.c_double),
                                            ctypes.POINTER(ctypes.c_double))
HVP_PROTOTYPE = ctypes.CFUNCTYPE(None, ctypes.c_int64, ctypes.POINTER(ctypes.c_double),
                                 ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double))



def _data(context: Any, builder: Any, arrtype: Any, arr: Any) -> Any:
    return context.make_array(arrtype)(context, builder, arr).data


@intrinsic
def call_path(typingctx: Any, address: Any, s: Any, out: Any) -> Any:
    """Call the C path function at ``address`` (:data:`PATH_SIGNATURE`) into ``out`` (6,)."""
    sig = types.void(types.int64, types.float64, out)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_DOUBLE, _DOUBLE_PTR])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [args[1], _data(context, builder, signature.args[2], args[2])])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def call_value_gradient(typingctx: Any, address: Any, m: Any, x: Any, grad: Any) -> Any:
    """Call the C function at ``address`` (:data:`VALUE_GRADIENT_SIGNATURE`): F, ∇F into ``grad``."""
    sig = types.float64(types.int64, types.int64, x, grad)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_DOUBLE, [_I64, _DOUBLE_PTR, _DOUBLE_PTR])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1], _data(context, builder, signature.args[2], args[2]),
                                 _data(context, builder, signature.args[3], args[3])])

    return sig, codegen


@intrinsic
def call_hvp(typingctx: Any, address: Any, m: Any, x: Any, v: Any, out: Any) -> Any:
    """Call the C function at ``address`` (:data:`HVP_SIGNATURE`): (∇²F) v into ``out``."""
    sig = types.void(types.int64, types.int64, x, v, out)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_I64, _DOUBLE_PTR, _DOUBLE_PTR, _DOUBLE_PTR])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [args[1]] + [_data(context, builder, signature.args[k], args[k])
                                      for k in (2, 3, 4)])
        return context.get_dummy_value()

    return sig, codegen


# ----------------------------------------------------------------------------------------------
# numpy bit generators, called through their C interface
# ----------------------------------------------------------------------------------------------


def bitgen_address(rng: np.random.Generator) -> int:
    """The address of ``rng``'s C bit generator (numpy's ``bitgen_t``: the state and the
    ``next_uint64``, ``next_uint32``, ``next_double`` functions), for :func:`next_double`,
    :func:`next_uint32` and the draws :func:`uniform` and :func:`integers`, which give the
    streams of ``rng.uniform`` and ``rng.integers`` and advance ``rng``. Valid while ``rng``
    lives; calls through it bypass the generator's lock (a kernel's threads must not share
    a generator)."""
    return rng.bit_generator.ctypes.bit_generator.value


def _bitgen_call(builder: Any, address: Any, field: int, result: Any) -> Any:
    """Call field ``field`` (a ``result (*)(void *state)``) of the ``bitgen_t`` at ``address``."""
    void_ptr = ir.IntType(8).as_pointer()
    fnty = ir.FunctionType(result, [void_ptr])
    struct = ir.LiteralStructType([void_ptr, fnty.as_pointer(), fnty.as_pointer(),
                                   fnty.as_pointer(), fnty.as_pointer()])
    bitgen = builder.inttoptr(address, struct.as_pointer())
    zero = ir.Constant(ir.IntType(32), 0)
    state = builder.load(builder.gep(bitgen, [zero, zero]))
    fn = builder.load(builder.gep(bitgen, [zero, ir.Constant(ir.IntType(32), field)]))
    return builder.call(builder.bitcast(fn, fnty.as_pointer()), [state])


@intrinsic
def next_double(typingctx: Any, address: Any) -> Any:
    """The next double in ``[0, 1)`` of the bit generator at ``address`` (:func:`bitgen_address`):
    what ``Generator.random()`` returns."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return _bitgen_call(builder, args[0], 3, _DOUBLE)

    return sig, codegen


@intrinsic
def next_uint32(typingctx: Any, address: Any) -> Any:
    """The next 32 random bits of the bit generator at ``address`` (:func:`bitgen_address`)."""
    sig = types.uint64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.zext(_bitgen_call(builder, args[0], 2, ir.IntType(32)), _I64)

    return sig, codegen


@intrinsic
def next_uint64(typingctx: Any, address: Any) -> Any:
    """The next 64 random bits of the bit generator at ``address`` (:func:`bitgen_address`)."""
    sig = types.uint64(types.int64)

    def codegen(context, builder, signature, args):
        return _bitgen_call(builder, args[0], 1, _I64)

    return sig, codegen


# numpy's ziggurat tables for the standard normal (numba's port of numpy's distributions
# carries the same tables: _ZIG_K, _ZIG_W, _ZIG_F, and the base layer's r and 1 / r).


@kernel(inline=True)
def standard_normal(address: int) -> float:
    """``Generator.standard_normal()`` of the bit generator at ``address``: numpy's
    ``random_standard_normal``, the ziggurat. 52 bits of one ``next_uint64`` scaled by the
    layer's width are the draw when they fall inside the layer's rectangle (about 99 % of
    draws); otherwise the wedge is tested against ``exp(-x^2 / 2)``, and the base layer's
    tail beyond ``r`` = 3.654 is drawn by Marsaglia's exponential method."""
    while True:
        r = next_uint64(address)
        idx = np.int64(r & np.uint64(0xFF))
        r = r >> np.uint64(8)
        sign = r & np.uint64(1)
        rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
        x = np.float64(rabs) * _ZIG_W[idx]
        if sign == np.uint64(1):
            x = -x
        if rabs < _ZIG_K[idx]:
            return x
        if idx == 0:
            while True:
                xx = -_ZIG_INV_R * math.log1p(-next_double(address))
                yy = -math.log1p(-next_double(address))
                if yy + yy > xx * xx:
                    if (rabs >> np.uint64(8)) & np.uint64(1):
                        return -(_ZIG_R + xx)
                    return _ZIG_R + xx
        elif ((_ZIG_F[idx - 1] - _ZIG_F[idx]) * next_double(address) + _ZIG_F[idx]
              < math.exp(-0.5 * x * x)):
            return x


@kernel(inline=True)
def uniform(address: int, low: float, high: float) -> float:
    """``Generator.uniform(low, high)`` of the bit generator at ``address``: numpy's
    ``low + (high - low) * next_double``."""
    return low + (high - low) * next_double(address)


@kernel(inline=True)
def integers(address: int, low: int, high: int) -> int:
    """``Generator.integers(low, high)`` (int64, ``high`` excluded, ``high - low < 2**32``) of
    the bit generator at ``address``: numpy's ``random_bounded_uint64_fill`` for a 32-bit
    range, Lemire's multiply-and-reject on ``next_uint32``."""
    rng = np.uint64(high - 1 - low)
    if rng == 0:
        return low
    if rng == np.uint64(0xFFFFFFFF):  # pragma: no cover - the draw's ranges are small
        return low + np.int64(next_uint32(address))
    excl = rng + np.uint64(1)
    m = next_uint32(address) * excl
    left = m & np.uint64(0xFFFFFFFF)
    if left < excl:
        threshold = (np.uint64(0xFFFFFFFF) - rng) % excl
        while left < threshold:
            m = next_uint32(address) * excl
            left = m & np.uint64(0xFFFFFFFF)
    return low + np.int64(m >> np.uint64(32))
