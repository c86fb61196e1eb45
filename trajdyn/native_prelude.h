/* The prelude of trajdyn's self-contained C modules (``trajdyn.native.c_source``
 * puts it first, after ``#define MODULE_NAME "<module>"``): the includes, a
 * checked buffer of n contiguous float64 ('d') or int64 ('q') items, and
 * VECTORIZE for the loops. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static int get(PyObject *o, Py_buffer *b, Py_ssize_t n, char kind, int writable,
               const char *name) {
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    const char *f = b->format;
    if (f != NULL && (f[0] == '=' || f[0] == '@' || f[0] == '<') && f[1] != 0) f++;
    int ok = f != NULL && f[1] == 0 && b->itemsize == 8
             && (kind == 'd' ? f[0] == 'd' : (f[0] == 'q' || f[0] == 'l'));
    if (!ok || b->len != n * 8) {
        PyBuffer_Release(b);
        PyErr_Format(PyExc_ValueError, MODULE_NAME ": %s must be %zd contiguous %s", name, n,
                     kind == 'd' ? "float64" : "int64");
        return -1;
    }
    return 0;
}

static void release(Py_buffer **all, int m) {
    for (int i = 0; i < m; i++) PyBuffer_Release(all[i]);
}

/* the loops vectorised (O3), with an AVX2 clone picked at load time where the CPU has
 * it: the same IEEE operations in the same order either way (no FMA contraction:
 * -ffp-contract=off), only wider */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define VECTORIZE __attribute__((optimize("O3"), target_clones("avx2", "default")))
#elif defined(__GNUC__) && !defined(__clang__)
#define VECTORIZE __attribute__((optimize("O3")))
#else
#define VECTORIZE
#endif
