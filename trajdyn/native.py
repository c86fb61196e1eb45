"""Optional compiled path: the dynamics of one robot as a C extension module.

The eight functions ``rne``, ``inertia``, ``gravload``, ``coriolis``,
``accel``, ``fkine``, ``jacobian`` and ``path_torque`` (as one stacked output)
of ``trajdyn.symbolic`` become one small
CPython extension per robot (a ``METH_FASTCALL`` function each), compiled once
with the system C compiler (``$CC``, default ``gcc``) into a cache directory
(``$TRAJDYN_CACHE``, else ``~/.cache/trajdyn``). A call then costs ~0.1 us of
Python plus the straight-line arithmetic: one state about what, or less than,
Pinocchio's C++ costs called from Python, and a batch a fraction of its C++
batch (``benchmarks/rne.py`` has the tables and where the time goes).

Each function gives the ordinary path's bits, not only its numbers to
round-off, so whether a module is loaded never changes a result:

- one state and batches below ``trajdyn._kernel.SMALL`` states, where the
  ordinary path is CasADi's VM: CasADi's generated C of the same Function (its
  instruction sequence, no FMA contraction: ``-ffp-contract=off``, libm's sin
  and cos);
- from ``SMALL`` states on, where it is the NumPy kernel: C of that kernel's
  own values (``_batch_source``; sin and cos from tan(q/2), ``numpy.tan``
  called on the batch's half angles), each a correctly rounded IEEE operation
  as in NumPy. ``accel`` on a batch stays on the ordinary path (LAPACK).

The extension checks its arguments itself and *accepts or declines*: exact
``numpy.ndarray`` of native float64, aligned and C-contiguous, of shape
``(n,)`` or one common ``(N, n)``, every value finite, gravity ``None`` or such
a ``(3,)`` array. Anything else (lists, other dtypes, wrong shapes, NaN,
infinities, an empty batch) returns ``None`` and the caller takes the ordinary
NumPy/CasADi path, which converts or raises exactly as it does without a
module: the error messages do not depend on whether one is loaded.

When a module is loaded (``FAST``, looked up by ``id(robot)``; the robot is
kept alive with it, so the id cannot be reused):

- at a robot's first call, if the cache already holds its module;
- after ``THRESHOLD`` calls of that robot (a loop), built in a background
  thread (one at a time, the compiler niced) while the calls go on through
  the ordinary path;
- at once with ``build(robot)``.

``TRAJDYN_NO_COMPILE=1`` turns loading and building off, ``suspended()`` sets
the loaded modules aside for a block, ``forget()`` drops them. No compiler, an
unwritable cache or a failed compilation leave the ordinary path.

The cache key is a SHA-256 of everything the generated source is a function
of: the robot's ``repr`` (every parameter, floats exactly), the source of the
trajdyn modules that build the expressions (this one included), the CasADi,
NumPy and Python versions and the compiler command. Computing it takes
microseconds, where generating the source takes a second, so a warm cache
costs nothing at start-up. The generated ``.c`` is kept beside each module.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType, SimpleNamespace

import casadi as ca
import numpy as np

from trajdyn import _kernel, symbolic
from trajdyn.robot import Robot

# (name, per-state inputs, takes gravity): outputs are vectors unless in _MATRIX;
# accel serves single states only (the ordinary batch path solves with LAPACK)
FUNCTIONS = (
    ("rne", 3, True),
    ("inertia", 1, False),
    ("gravload", 1, True),
    ("coriolis", 2, False),
    ("accel", 3, True),
    ("fkine", 1, False),
    ("jacobian", 1, False),
    ("path_torque", 3, True),  # symbolic.path_torque_stacked: (a, b, G) as one (3n,) output
)
_STACKED = {"path_torque": "path_torque_stacked"}  # the symbolic Function of a name
_MATRIX = {"inertia", "coriolis", "fkine", "jacobian"}
_SINGLE_ONLY = {"accel"}
THRESHOLD = 200  # calls of one robot before its module is built in the background
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno")

FAST: dict[int, ModuleType] = {}  # id(robot) -> loaded module
_KEEP: dict[int, Robot] = {}  # keeps the robots of FAST alive (their ids stay theirs)
_SEEN: dict[int, int] = {}  # id(robot) -> calls seen without a module (a hint only)
_DONE: set[int] = set()  # ids whose module is loaded, being built, or unavailable
_LOCK = threading.Lock()
_FAILED: dict[str, str] = {}  # compiler -> why it failed in this process (not retried)
_THREADS: list[threading.Thread] = []  # background builds (tests join them)
_OFF: list[bool] = []  # non-empty inside ``suspended()``
_BACKGROUND = threading.Lock()


def disabled() -> bool:
    """True when ``TRAJDYN_NO_COMPILE`` is set to anything but '' or '0'."""
    return os.environ.get("TRAJDYN_NO_COMPILE", "") not in ("", "0")


def cache_dir() -> Path:
    """``$TRAJDYN_CACHE``, else ``~/.cache/trajdyn``."""
    env = os.environ.get("TRAJDYN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "trajdyn"


def _decline(*args: object) -> None:
    return None


# what a robot without a module calls: every function declines (see ``miss``)
_NONE = SimpleNamespace(**{name: _decline for name, _, _ in FUNCTIONS})


def miss(robot: Robot) -> SimpleNamespace:
    """Note a call that found no module for ``robot`` (load or build one in time) and
    return a stand-in whose functions all decline (``None``).

    So every numeric function enters the compiled path with one expression,
    ``(FAST.get(id(robot)) or miss(robot)).rne(q, qd, qdd, g)``: the module's
    result, or ``None`` for the ordinary path to take the call. A hit costs the
    dictionary lookup and no Python call (a helper function around it would add
    ~40 ns to a single state's 0.3-0.5 us). A miss is cheap too: a robot
    already decided on costs one set lookup.
    """
    key = id(robot)
    if key in _DONE or _OFF:
        return _NONE
    seen = _SEEN.get(key, 0)
    if not seen and len(_SEEN) >= 4096:  # ids of robots long gone: start over
        _SEEN.clear()
    _SEEN[key] = seen + 1
    if seen == 0 or seen + 1 >= THRESHOLD:
        try:
            _decide(robot, background=seen > 0)
        except Exception as exc:  # an optional accelerator must never break a call
            _DONE.add(key)
            warnings.warn(f"trajdyn.native: not used ({exc!r})", RuntimeWarning, stacklevel=3)
    return _NONE


def _decide(robot: Robot, background: bool) -> None:
    if disabled():
        return  # re-checked on every decision: the variable may be set later
    with _LOCK:
        key = id(robot)
        if key in _DONE:
            return
        path = _so_path(robot)
        if path.exists():
            _DONE.add(key)
            _load_into(robot, path)
            return
        if not background:
            return
        _DONE.add(key)
    thread = threading.Thread(target=_build_quietly, args=(robot,), daemon=True)
    _THREADS.append(thread)
    thread.start()


def _build_quietly(robot: Robot) -> None:
    try:
        with _BACKGROUND:  # one background build at a time, its compiler niced
            build(robot, nice=True)
    except Exception as exc:  # a background build must never break the caller
        warnings.warn(f"trajdyn.native: build failed ({exc})", RuntimeWarning, stacklevel=1)


def build(robot: Robot, nice: bool = False) -> ModuleType | None:
    """Build (or load from the cache) ``robot``'s module and use it from now on.

    Returns the module, or ``None`` when compilation is disabled
    (``TRAJDYN_NO_COMPILE``) or no C compiler works here. Compiling takes 1-10 s
    (the 7-joint arms' Coriolis matrix is the bulk); ``nice``: run the compiler
    at the lowest CPU priority.
    """
    if disabled():
        return None
    key = id(robot)
    if key in FAST:
        return FAST[key]
    path = _so_path(robot)
    if not path.exists():
        if _compiler() in _FAILED:
            return None
        try:
            _compile(robot, path, nice)
        except subprocess.CalledProcessError as exc:  # this robot's source: say so, go on
            err = exc.stderr.decode(errors="replace")[-500:] if exc.stderr else ""
            msg = f"trajdyn.native: {robot.name}: {exc}\n{err}"
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
            return None
        except (OSError, subprocess.SubprocessError) as exc:  # no compiler, or it hangs
            _FAILED[_compiler()] = str(exc)
            return None
    with _LOCK:
        _DONE.add(key)
        return _load_into(robot, path)


_SOURCE_MODULES: dict[tuple[str, str], ModuleType | None] = {}
_PRELUDE = Path(__file__).with_name("native_prelude.h")


def c_source(module: str, body: str) -> str:
    """The whole C source of module ``module``: ``#define MODULE_NAME``, the shared
    prelude (``trajdyn/native_prelude.h``: includes, the checked buffer ``get``,
    ``release``, ``VECTORIZE``) and ``body``; for ``load_source``."""
    return f'#define MODULE_NAME "{module}"\n{_PRELUDE.read_text()}\n{body}'


def load_source(module: str, source: str) -> ModuleType | None:
    """A self-contained C extension ``source`` (its ``PyInit_<module>``) compiled once into
    the cache (``trajdyn_<module>_<hash>``, the hash of the source, the Python version
    and the compiler) and loaded; ``None`` when compiling is disabled
    (``TRAJDYN_NO_COMPILE``), no C compiler works or the module does not load. Decided
    once per process and source (``planners.topp.passes`` compiles its passes so)."""
    if disabled():
        return None
    ident = (module, source)
    with _LOCK:
        if ident in _SOURCE_MODULES:
            return _SOURCE_MODULES[ident]
        suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
        ident_all = (source, sys.version, suffix, _compiler(), CFLAGS)
        key = hashlib.sha256(repr(ident_all).encode()).hexdigest()[:24]
        path = cache_dir() / f"trajdyn_{module}_{key}{suffix}"
        out: ModuleType | None = None
        try:
            if not path.exists():
                if _compiler() in _FAILED:
                    raise OSError(_FAILED[_compiler()])
                _compile_source(source, path)
            loader = importlib.machinery.ExtensionFileLoader(module, str(path))
            spec = importlib.util.spec_from_file_location(module, str(path), loader=loader)
            out = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
            loader.exec_module(out)
        except subprocess.CalledProcessError as exc:  # the source itself: say so
            err = exc.stderr.decode(errors="replace")[-500:] if exc.stderr else ""
            warnings.warn(f"trajdyn.native: {module}: {exc}\n{err}", RuntimeWarning, stacklevel=2)
            out = None
        except (ImportError, OSError, subprocess.SubprocessError) as exc:
            if not path.exists():  # no compiler, or it hangs: not retried in this process
                _FAILED.setdefault(_compiler(), str(exc))
            out = None
        _SOURCE_MODULES[ident] = out
        return out


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Within the block every call takes the ordinary path (benchmarks, tests).

    The loaded modules are put aside and none is loaded or built meanwhile.
    """
    with _LOCK:
        saved = dict(FAST)
        FAST.clear()
    _OFF.append(True)
    try:
        yield
    finally:
        _OFF.pop()
        with _LOCK:
            FAST.update(saved)


def forget(robot: Robot | None = None) -> None:
    """Stop using the compiled module of ``robot`` (of every robot: ``None``).

    The ordinary path serves the calls again; the cache on disk is kept.
    """
    with _LOCK:
        keys = list(FAST) if robot is None else [id(robot)]
        for key in keys:
            FAST.pop(key, None)
            _KEEP.pop(key, None)
        if robot is None:
            _DONE.clear()
            _SEEN.clear()
        else:
            _DONE.discard(id(robot))
            _SEEN.pop(id(robot), None)


def _load_into(robot: Robot, path: Path) -> ModuleType | None:
    name = path.name.split(".")[0]
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    try:
        module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        loader.exec_module(module)
    except (ImportError, OSError) as exc:  # a damaged cache entry: keep the ordinary path
        warnings.warn(f"trajdyn.native: cannot load {path} ({exc})", RuntimeWarning, stacklevel=2)
        return None
    _KEEP[id(robot)] = robot
    FAST[id(robot)] = module
    return module


_SOURCES = ("newton_euler.py", "chain.py", "symbolic.py", "native.py", "robot.py", "_kernel.py")
_SOURCE_HASH: list[str] = []


def _key(robot: Robot) -> str:
    if not _SOURCE_HASH:
        h = hashlib.sha256()
        here = Path(__file__).parent
        for name in _SOURCES:
            h.update((here / name).read_bytes())
        _SOURCE_HASH.append(h.hexdigest())
    ident = (
        repr(robot),
        _SOURCE_HASH[0],
        ca.__version__,
        np.__version__,
        sys.version,
        sysconfig.get_config_var("EXT_SUFFIX"),
        _compiler(),
        CFLAGS,
    )
    return hashlib.sha256(repr(ident).encode()).hexdigest()[:24]


def _so_path(robot: Robot) -> Path:
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return cache_dir() / f"trajdyn_{_key(robot)}{suffix}"


def _compiler() -> str:
    return os.environ.get("CC") or "gcc"


def _compile(robot: Robot, path: Path, nice: bool = False) -> None:
    name = path.name.split(".")[0]
    _compile_source(generate(robot, name), path, nice)


def _compile_source(source: str, path: Path, nice: bool = False) -> None:
    cc = shutil.which(_compiler())
    if cc is None:
        raise OSError(f"no C compiler ({_compiler()!r}) on PATH")
    if not Path(sysconfig.get_paths()["include"], "Python.h").exists():
        raise OSError("no Python.h (install the Python development headers)")
    name = path.name.split(".")[0]
    path.parent.mkdir(parents=True, exist_ok=True)
    _sweep(path.parent)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix="build-") as tmp:
        c_file = Path(tmp) / f"{name}.c"
        c_file.write_text(source)
        out = Path(tmp) / path.name
        niced = shutil.which("nice") if nice else None
        cmd = [
            *([niced, "-n", "19"] if niced else []),
            cc,
            *CFLAGS,
            f"-I{sysconfig.get_paths()['include']}",
            f"-I{np.get_include()}",
            str(c_file),
            "-o",
            str(out),
            "-lm",
        ]
        subprocess.run(cmd, check=True, capture_output=True, timeout=600)  # noqa: S603
        os.replace(out, path)  # atomic: a concurrent loader sees all or nothing
        (path.parent / f"{name}.c").write_text(source)  # kept for whoever reads the cache


def _sweep(cache: Path, age: float = 3600.0) -> None:
    """Remove build directories older than ``age`` s: a process that ended while
    its background build ran leaves one behind."""
    now = time.time()
    for d in cache.glob("build-*"):
        with contextlib.suppress(OSError):
            if now - d.stat().st_mtime > age:
                shutil.rmtree(d, ignore_errors=True)


def generate(robot: Robot, module: str) -> str:
    """The C source of ``robot``'s extension module named ``module``."""
    n = robot.n
    cg = ca.CodeGenerator(module, {"with_header": False, "casadi_real": "double"})
    fns = []
    for name, _, _ in FUNCTIONS:
        fn = getattr(symbolic, _STACKED.get(name, name))(robot)
        cg.add(fn)
        fns.append(fn)
    gravity = ", ".join(repr(float(x)) for x in robot.gravity)
    parts = [
        "#define PY_SSIZE_T_CLEAN\n#include <Python.h>\n"
        "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION\n#include <numpy/arrayobject.h>\n",
        cg.dump(),
        _DRIVER.replace("@N@", str(n))
        .replace("@GRAVITY@", gravity)
        .replace("@SMALL@", str(_kernel.SMALL)),
    ]
    table = []
    for (name, k, grav), fn in zip(FUNCTIONS, fns, strict=True):
        rows, cols = fn.size_out(0)
        big = "NULL"
        if name not in _SINGLE_ONLY:
            body = _batch_source(fn, name, k)
            if body is not None:
                parts.append(body)
                big = f"big_{name}"
        parts.append(
            f"static casadi_real w_{name}[{max(fn.sz_w(), 1)}];\n"
            f"static casadi_int iw_{name}[{max(fn.sz_iw(), 1)}];\n"
            f"static const casadi_real* arg_{name}[{max(fn.sz_arg(), 4)}];\n"
            f"static casadi_real* res_{name}[{max(fn.sz_res(), 1)}];\n"
            f"static td_spec spec_{name} = {{{name}, {k}, {int(grav)}, {rows}, {cols}, "
            f"{int(name in _MATRIX)}, {int(name not in _SINGLE_ONLY)}, w_{name}, iw_{name}, "
            f"arg_{name}, res_{name}, {big}}};\n"
            f"static PyObject* py_{name}(PyObject* self, PyObject* const* args, "
            f"Py_ssize_t nargs) {{ return td_call(&spec_{name}, args, nargs); }}\n"
        )
        table.append(f'  {{"{name}", (PyCFunction)(void(*)(void))py_{name}, METH_FASTCALL, NULL}},')
    parts.append(
        "static PyMethodDef td_methods[] = {\n"
        + "\n".join(table)
        + "\n  {NULL, NULL, 0, NULL}\n};\n"
        f'static struct PyModuleDef td_module = {{PyModuleDef_HEAD_INIT, "{module}", NULL, -1, '
        "td_methods};\n"
        f"PyMODINIT_FUNC PyInit_{module}(void) {{\n"
        "  import_array();\n"
        '  PyObject* np = PyImport_ImportModule("numpy");\n'
        "  if (np == NULL) return NULL;\n"
        '  td_tan = PyObject_GetAttrString(np, "tan");\n'
        "  Py_DECREF(np);\n"
        "  if (td_tan == NULL) return NULL;\n"
        "  return PyModule_Create(&td_module);\n}\n"
    )
    return "\n".join(parts)


_C_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}


def _batch_source(fn: ca.Function, name: str, n_state: int) -> str | None:
    """C for a batch of at least ``SMALL`` states, bit for bit the NumPy kernel's.

    The values are those ``trajdyn._kernel`` evaluates (CasADi's, with each sin
    and cos pair from t = tan(q/2)); every one is a correctly rounded IEEE
    operation, so C and NumPy agree exactly, except tan, which NumPy computes
    with its own vectorised routine: the module calls ``numpy.tan`` on the
    half angles of the whole batch first. ``None`` if an operation has no exact
    C twin here (the batch then stays on the NumPy kernel).
    """
    try:
        values, outputs, constants = _kernel._values(fn)
    except NotImplementedError:  # the NumPy kernel cannot take it either
        return None
    values, outputs = _kernel._half_angle(values, outputs, constants)
    half = f"k{constants.index(0.5)}" if 0.5 in constants else None
    rows, cols = fn.size_out(0)

    def const(c: float) -> str:
        if c != c or c in (float("inf"), float("-inf")):
            return "NAN" if c != c else ("INFINITY" if c > 0 else "-INFINITY")
        return repr(c)

    def ref(a: int | str) -> str:
        if isinstance(a, int):
            return f"v{a}"
        if a[0] == "k":
            return const(constants[int(a[1:])])
        i, e = (int(x) for x in a[1:].split("_"))
        return f"g[{e}]" if i == n_state else f"x{i}[{e}]"

    tans: list[str] = []  # the inputs whose half angle each tan slot takes
    lines = []
    for i, v in enumerate(values):
        a = [ref(x) for x in v.args]
        if v.op in _C_BINARY:
            expr = f"{a[0]} {_C_BINARY[v.op]} {a[1]}"
        elif v.op == ca.OP_NEG:
            expr = f"-{a[0]}"
        elif v.op == ca.OP_SQ:
            expr = f"{a[0]} * {a[0]}"
        elif v.op == ca.OP_TWICE:
            expr = f"{a[0]} * 2.0"
        elif v.op == ca.OP_ASSIGN:
            expr = a[0]
        elif v.op == ca.OP_SIGN:  # numpy.sign: +0.0 at +-0, NaN at NaN
            expr = f"({a[0]} > 0 ? 1.0 : ({a[0]} < 0 ? -1.0 : ({a[0]} == 0 ? 0.0 : {a[0]})))"
        elif v.op == ca.OP_TAN:
            m = v.args[0]
            arg = values[m] if isinstance(m, int) else None
            if (
                arg is None
                or arg.op != ca.OP_MUL
                or not isinstance(arg.args[0], str)
                or arg.args[0][0] != "i"
                or arg.args[1] != half
            ):
                return None
            i_in, e_in = (int(x) for x in arg.args[0][1:].split("_"))
            if i_in >= n_state:
                return None
            expr = f"h[{len(tans)} * N + k]"
            tans.append(f"x_{i_in}[k * TD_N + {e_in}]")
        else:
            return None
        lines.append(f"    const double v{i} = {expr};")
    for out, src in outputs:
        e = int(out.split("_")[1])
        r, c = e % rows, e // rows
        lines.append(f"    y[k * {rows * cols} + {r * cols + c}] = {ref(src)};")
    heads = [f"    const double* x{i} = x[{i}] + k * TD_N;" for i in range(n_state)]
    fill = "\n".join(
        f"  for (npy_intp k = 0; k < N; ++k) h[{j} * N + k] = {src} * 0.5;"
        for j, src in enumerate(tans)
    )
    return (
        f"static int big_{name}(const double** x, const double* g, double* y, npy_intp N) {{\n"
        + "".join(f"  const double* x_{i} = x[{i}];\n" for i in range(n_state))
        + "  (void)g;\n"
        + f"  npy_intp hd[2] = {{{max(len(tans), 1)}, N}};\n"
        + "  PyObject* H = PyArray_SimpleNew(2, hd, NPY_DOUBLE);\n"
        + "  if (H == NULL) return -1;\n"
        + "  double* h = (double*)PyArray_DATA((PyArrayObject*)H);\n"
        + fill
        + "\n"
        + ("  if (td_tan_inplace(H)) { Py_DECREF(H); return -1; }\n" if tans else "")
        + "  Py_BEGIN_ALLOW_THREADS  /* locals only from here: other threads may run */\n"
        + "  for (npy_intp k = 0; k < N; ++k) {\n"
        + "\n".join(heads + lines)
        + "\n  }\n  Py_END_ALLOW_THREADS\n  Py_DECREF(H);\n  return 0;\n}\n"
    )


# The argument checks and the loop over a batch, shared by every function.
# td_in declines (returns NULL) rather than raise: the caller's ordinary path
# then produces the documented error.
_DRIVER = r"""
#include <math.h>
#define TD_N @N@
#define TD_SMALL @SMALL@  /* trajdyn._kernel.SMALL: from here on, the NumPy kernel's twin */
static const casadi_real td_gravity[3] = {@GRAVITY@};
static PyObject* td_tan;  /* numpy.tan */

typedef struct {
  int (*f)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
  int n_state, has_g, rows, cols, matrix, batch;
  casadi_real* w; casadi_int* iw; const casadi_real** arg; casadi_real** res;
  int (*big)(const double**, const double*, double*, npy_intp);
} td_spec;

static int td_tan_inplace(PyObject* H) {
  PyObject* r = PyObject_CallFunctionObjArgs(td_tan, H, H, NULL);
  if (r == NULL) return -1;
  Py_DECREF(r);
  return 0;
}

static int td_finite(const double* x, npy_intp k) {
  double acc = 0.0;  /* x * 0 is 0 for finite x, NaN for NaN and +-inf */
  for (npy_intp i = 0; i < k; ++i) acc += x[i] * 0.0;
  return acc == 0.0;
}

/* the data of an exact float64 ndarray of shape (n,) (*N = 0) or (N, n), or NULL */
static const double* td_in(PyObject* o, npy_intp n, npy_intp* N) {
  if (Py_TYPE(o) != &PyArray_Type) return NULL;
  PyArrayObject* a = (PyArrayObject*)o;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || !PyArray_ISALIGNED(a)
      || !PyArray_IS_C_CONTIGUOUS(a)) return NULL;
  int nd = PyArray_NDIM(a);
  npy_intp* d = PyArray_DIMS(a);
  if (nd == 1 && d[0] == n) *N = 0;
  else if (nd == 2 && d[1] == n && d[0] > 0) *N = d[0];
  else return NULL;
  return (const double*)PyArray_DATA(a);
}

static PyObject* td_call(td_spec* s, PyObject* const* args, Py_ssize_t nargs) {
  const double* x[4];
  npy_intp N = 0, Ni = 0;
  if (nargs != s->n_state + s->has_g) Py_RETURN_NONE;
  for (int i = 0; i < s->n_state; ++i) {
    x[i] = td_in(args[i], TD_N, &Ni);
    if (x[i] == NULL || (i > 0 && Ni != N)) Py_RETURN_NONE;
    N = Ni;
  }
  if (N && (!s->batch || (N >= TD_SMALL && s->big == NULL))) Py_RETURN_NONE;
  npy_intp states = N ? N : 1;
  for (int i = 0; i < s->n_state; ++i)
    if (!td_finite(x[i], states * TD_N)) Py_RETURN_NONE;
  const double* g = td_gravity;
  if (s->has_g && args[s->n_state] != Py_None) {
    npy_intp Ng = 0;
    g = td_in(args[s->n_state], 3, &Ng);
    if (g == NULL || Ng != 0 || !td_finite(g, 3)) Py_RETURN_NONE;
  }
  npy_intp dims[3];
  int nd = 0;
  if (N) dims[nd++] = N;
  dims[nd++] = s->rows;
  if (s->matrix) dims[nd++] = s->cols;
  PyObject* out = PyArray_SimpleNew(nd, dims, NPY_DOUBLE);
  if (out == NULL) return NULL;
  double* y = (double*)PyArray_DATA((PyArrayObject*)out);
  if (N >= TD_SMALL) {  /* the NumPy kernel's values, bit for bit */
    if (s->big(x, g, y, N)) { Py_DECREF(out); return NULL; }
    return out;
  }
  npy_intp size = (npy_intp)s->rows * s->cols;
  double tmp[s->matrix ? size : 1];
  for (npy_intp k = 0; k < states; ++k) {
    for (int i = 0; i < s->n_state; ++i) s->arg[i] = x[i] + k * TD_N;
    if (s->has_g) s->arg[s->n_state] = g;
    double* yk = y + k * size;
    s->res[0] = s->matrix ? tmp : yk;
    s->f(s->arg, s->res, s->iw, s->w, 0);
    if (s->matrix)  /* CasADi writes column-major, NumPy reads row-major */
      for (int r = 0; r < s->rows; ++r)
        for (int c = 0; c < s->cols; ++c) yk[r * s->cols + c] = tmp[c * s->rows + r];
  }
  return out;
}
"""
