"""The damped least-squares IK loop of ``trajdyn.inverse_kinematics`` in C, per robot.

The tool pose and geometric Jacobian are CasADi's generated C of the same
expressions ``trajdyn.fkine`` and ``trajdyn.jacobian`` evaluate
(``trajdyn.symbolic``, one Function with both outputs so that they share their
subexpressions); the loop around them (error, damping, Cholesky solve, limits,
the library's nearest starts, restarts) is the NumPy loop's, step for step,
from the same starts. Results agree with the NumPy path to the solver's tolerance,
not bit for bit (LAPACK's solve against the Cholesky factorisation here).

The module is compiled once per robot through ``trajdyn.native.load_source``
(the cache, ``TRAJDYN_NO_COMPILE`` and a missing compiler behave as for the
dynamics); ``module(robot)`` is ``None`` where no compiled module is available.
"""

from __future__ import annotations

import functools
import hashlib
from types import ModuleType

import casadi as ca
import numpy as np

from trajdyn import native, symbolic
from trajdyn.robot import Robot

_DRIVER = r"""
#include <math.h>
#include <string.h>
#define TD_N @N@
static const int td_free[TD_N] = {@FREE@};   /* revolute without limits: wrapped */
static const int td_rev[TD_N] = {@REV@};
static const double td_lo[TD_N] = {@LO@};
static const double td_hi[TD_N] = {@HI@};
/* T (col-major 4x4) and J (col-major 6 x n) at q; the work arrays on the stack, so that
   calls in several threads (the loops release the GIL) share nothing */
static void td_fkjac(const double* q, double* T, double* J) {
  casadi_real w[@SZW@];
  casadi_int iw[@SZIW@];
  const casadi_real* arg[@SZARG@] = {q};
  casadi_real* res[@SZRES@] = {T, J};
  td_fkjac_fn(arg, res, iw, w, 0);
}

/* rotation vector of Rt R^T (both row-major 3x3); see rotation_error */
static void td_logerr(const double* Rt, const double* R, double* out) {
  double E[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      E[3 * i + j] = Rt[3 * i] * R[3 * j] + Rt[3 * i + 1] * R[3 * j + 1]
                     + Rt[3 * i + 2] * R[3 * j + 2];
  double v[3] = {0.5 * (E[7] - E[5]), 0.5 * (E[2] - E[6]), 0.5 * (E[3] - E[1])};
  double s = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  double c = 0.5 * (E[0] + E[4] + E[8] - 1.0);
  double angle = atan2(s, c);
  if (c >= -0.99) {
    double scale = s > 1e-12 ? angle / s : 1.0;
    for (int i = 0; i < 3; ++i) out[i] = v[i] * scale;
    return;
  }
  double S[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      S[3 * i + j] = 0.5 * (E[3 * i + j] + E[3 * j + i]) - (i == j ? c : 0.0);
  int col = 0;
  if (S[4] > S[0]) col = 1;
  if (S[8] > S[4 * col]) col = 2;
  double u[3] = {S[col], S[3 + col], S[6 + col]};
  double nu = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  double dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
  double sign = dot < 0 ? -1.0 : 1.0;
  for (int i = 0; i < 3; ++i) out[i] = u[i] / nu * sign * angle;
}

static double td_wrap(double x) {  /* (x + pi) mod 2 pi - pi, as numpy's % */
  double y = fmod(x + M_PI, 2.0 * M_PI);
  if (y < 0) y += 2.0 * M_PI;
  return y - M_PI;
}

/* revolute joints by whole turns into their limits where possible; 1 if all inside */
static int td_into_limits(double* q) {
  int inside = 1;
  for (int j = 0; j < TD_N; ++j) {
    if (td_rev[j] && (q[j] < td_lo[j] || q[j] > td_hi[j])) {
      double lo = isfinite(td_lo[j]) ? td_lo[j] : -M_PI;
      double cand = q[j] + ceil((lo - q[j]) / (2.0 * M_PI)) * (2.0 * M_PI);
      if (cand <= td_hi[j]) q[j] = cand;
    }
    if (q[j] < td_lo[j] || q[j] > td_hi[j]) inside = 0;
  }
  return inside;
}

/* the largest amount (rad, m) by which q, revolute joints turned into their limits where
   whole turns can, lies outside a joint's limits; <= 0 inside */
static double td_violation(const double* q) {
  double qs[TD_N], worst = -INFINITY;
  memcpy(qs, q, sizeof qs);
  td_into_limits(qs);
  for (int j = 0; j < TD_N; ++j) {
    double v = fmax(td_lo[j] - qs[j], qs[j] - td_hi[j]);
    if (v > worst) worst = v;
  }
  return worst;
}

typedef struct {
  const double *Tt, *tool;  /* target row-major 4x4; tool row-major 4x4 or NULL */
  int position_only;
  double tol_p, tol_r, k, lam_min, leave;
} td_task;

/* the library of starts: K configurations (K x n) and their tool poses as features, one
   feature a row (13 x K: position, wr * rotation row-major, the squared norm of those 12),
   so that the distances of a block of entries vectorise */
typedef struct {
  const double *q, *F;
  long K;
  int M;
  double wr;
} td_lib;

#define TD_MAXM 64
#define TD_BLOCK 64
/* d[b] = sum_i F[i][k0 + b] f[i] over b < nb, the sum in the order of i */
static void td_dots(const double* F, long K, long k0, int nb, const double* f, double* d) {
  for (int b = 0; b < TD_BLOCK; ++b) d[b] = 0.0;
  if (nb == TD_BLOCK) {
    for (int i = 0; i < 12; ++i) {
      const double* Fi = F + i * K + k0;
      double fi = f[i];
      for (int b = 0; b < TD_BLOCK; ++b) d[b] += Fi[b] * fi;
    }
  } else {
    for (int i = 0; i < 12; ++i) {
      const double* Fi = F + i * K + k0;
      for (int b = 0; b < nb; ++b) d[b] += Fi[b] * f[i];
    }
  }
}

/* the (at most M) library entries whose tool poses lie nearest the target's in the
   features' distance, nearest first, ties to the lower index; returns how many */
static int td_nearest(const td_lib* lib, const double* Tt, long* order) {
  double f[12], best[TD_MAXM], d[TD_BLOCK];
  for (int i = 0; i < 3; ++i) {
    f[i] = Tt[4 * i + 3];
    for (int j = 0; j < 3; ++j) f[3 + 3 * i + j] = lib->wr * Tt[4 * i + j];
  }
  int m = 0, M = lib->M;
  long K = lib->K;
  const double* norm2 = lib->F + 12 * K;
  for (long k0 = 0; k0 < K; k0 += TD_BLOCK) {
    int nb = K - k0 < TD_BLOCK ? (int)(K - k0) : TD_BLOCK;
    td_dots(lib->F, K, k0, nb, f, d);
    for (int b = 0; b < nb; ++b) {
      double dk = norm2[k0 + b] - 2.0 * d[b];  /* |f - F|^2 - |f|^2 */
      if (m < M || dk < best[m - 1]) {
        int j = m < M ? m++ : M - 1;
        while (j > 0 && best[j - 1] > dk) {
          best[j] = best[j - 1];
          order[j] = order[j - 1];
          --j;
        }
        best[j] = dk;
        order[j] = k0 + b;
      }
    }
  }
  return m;
}

/* position and orientation error of q; fills e (6), J (6 x n row-major, tool point) */
static void td_error(const td_task* t, const double* q, double* e, double* Jr, double* dp,
                     double* dr) {
  double T[16], J[6 * TD_N], R[9], p[3];
  td_fkjac(q, T, J);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R[3 * i + j] = T[4 * j + i];
    p[i] = T[12 + i];
  }
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < TD_N; ++j) Jr[TD_N * i + j] = J[6 * j + i];
  if (t->tool) {
    const double* X = t->tool;
    double r[3], R2[9];
    for (int i = 0; i < 3; ++i) r[i] = R[3 * i] * X[3] + R[3 * i + 1] * X[7] + R[3 * i + 2] * X[11];
    for (int i = 0; i < 3; ++i) {
      p[i] += r[i];
      for (int j = 0; j < 3; ++j)
        R2[3 * i + j] = R[3 * i] * X[j] + R[3 * i + 1] * X[4 + j] + R[3 * i + 2] * X[8 + j];
    }
    memcpy(R, R2, sizeof R);
    for (int j = 0; j < TD_N; ++j) {  /* v + w x r */
      double wx = Jr[3 * TD_N + j], wy = Jr[4 * TD_N + j], wz = Jr[5 * TD_N + j];
      Jr[j] += wy * r[2] - wz * r[1];
      Jr[TD_N + j] += wz * r[0] - wx * r[2];
      Jr[2 * TD_N + j] += wx * r[1] - wy * r[0];
    }
  }
  const double* Tt = t->Tt;
  double Rt[9];
  for (int i = 0; i < 3; ++i) {
    e[i] = Tt[4 * i + 3] - p[i];
    for (int j = 0; j < 3; ++j) Rt[3 * i + j] = Tt[4 * i + j];
  }
  td_logerr(Rt, R, e + 3);
  *dp = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
  *dr = sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
}

/* one target: returns ok. Search s starts at start (s = 0, when given), then at the
   library's nearest entries, then at configs[0], configs[1], ... */
static int td_solve_one(const td_task* t, const double* start, const td_lib* lib,
                        const double* configs, int it_max, int s_max, double* qout, long* its,
                        long* searches, double* dp_out, double* dr_out) {
  double q[TD_N], e[6], J[6 * TD_N], A[TD_N * TD_N], g[TD_N], best[TD_N];
  double best_E = INFINITY;
  long order[TD_MAXM];
  int own = start ? 1 : 0, near = -1;  /* near: library entries, found when first needed */
  int m = t->position_only ? 3 : 6;
  *its = 0;
  for (int s = 0; s < s_max; ++s) {
    *searches = s + 1;
    if (s >= own && near < 0) near = lib->M > 0 ? td_nearest(lib, t->Tt, order) : 0;
    const double* q_s = s < own ? start
                        : s < own + near ? lib->q + order[s - own] * TD_N
                        : configs + (long)(s - own - near) * TD_N;
    memcpy(q, q_s, sizeof q);
    if (s == 0) memcpy(best, q, sizeof best);
    for (int it = 0;; ++it) {
      double dp, dr;
      td_error(t, q, e, J, &dp, &dr);
      double E = 0.0;
      for (int i = 0; i < m; ++i) E += 0.5 * e[i] * e[i];
      if (dp <= t->tol_p && (t->position_only || dr <= t->tol_r)) {
        double qs[TD_N];
        memcpy(qs, q, sizeof q);
        if (td_into_limits(qs)) {
          memcpy(qout, qs, sizeof qs);
          *dp_out = dp; *dr_out = dr;
          return 1;
        }
        break;  /* a solution outside the limits: restart */
      }
      if (E < best_E) { best_E = E; memcpy(best, q, sizeof q); }
      if (it >= it_max) break;
      /* (J^T J + lambda I) dq = J^T e, by Cholesky */
      double lam = t->k * E + t->lam_min;
      for (int a = 0; a < TD_N; ++a) {
        double ga = 0.0;
        for (int i = 0; i < m; ++i) ga += J[TD_N * i + a] * e[i];
        g[a] = ga;
        for (int b = 0; b <= a; ++b) {
          double s2 = 0.0;
          for (int i = 0; i < m; ++i) s2 += J[TD_N * i + a] * J[TD_N * i + b];
          A[TD_N * a + b] = s2 + (a == b ? lam : 0.0);
        }
      }
      for (int a = 0; a < TD_N; ++a) {
        double d = A[TD_N * a + a];
        for (int c = 0; c < a; ++c) d -= A[TD_N * a + c] * A[TD_N * a + c];
        d = sqrt(d);
        A[TD_N * a + a] = d;
        for (int b = a + 1; b < TD_N; ++b) {
          double v = A[TD_N * b + a];
          for (int c = 0; c < a; ++c) v -= A[TD_N * b + c] * A[TD_N * a + c];
          A[TD_N * b + a] = v / d;
        }
      }
      for (int a = 0; a < TD_N; ++a) {
        double v = g[a];
        for (int c = 0; c < a; ++c) v -= A[TD_N * a + c] * g[c];
        g[a] = v / A[TD_N * a + a];
      }
      for (int a = TD_N - 1; a >= 0; --a) {
        double v = g[a];
        for (int c = a + 1; c < TD_N; ++c) v -= A[TD_N * c + a] * g[c];
        g[a] = v / A[TD_N * a + a];
      }
      double qn[TD_N], moved = 0.0;
      int finite = 1;
      for (int a = 0; a < TD_N; ++a) {
        qn[a] = q[a] + g[a];
        if (td_free[a]) qn[a] = td_wrap(qn[a]);
        if (!isfinite(qn[a])) finite = 0;
        double d = fabs(qn[a] - q[a]);
        if (d > moved) moved = d;
      }
      if (finite) memcpy(q, qn, sizeof q);
      ++*its;
      /* far outside the limits: it would converge there, restart at once */
      if (td_violation(q) > t->leave) break;
      if (!finite || moved < 1e-12) it = it_max;  /* checked once more, then a restart */
    }
  }
  memcpy(qout, best, sizeof best);
  for (int a = 0; a < TD_N; ++a) {
    if (qout[a] < td_lo[a]) qout[a] = td_lo[a];
    if (qout[a] > td_hi[a]) qout[a] = td_hi[a];
  }
  double dp, dr;
  td_error(t, qout, e, J, &dp, &dr);
  *dp_out = dp; *dr_out = dr;
  return 0;
}

static const double* td_arr(PyObject* o, int nd, const npy_intp* shape) {
  if (Py_TYPE(o) != &PyArray_Type) return NULL;
  PyArrayObject* a = (PyArrayObject*)o;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || !PyArray_ISALIGNED(a)
      || !PyArray_IS_C_CONTIGUOUS(a) || PyArray_NDIM(a) != nd) return NULL;
  for (int i = 0; i < nd; ++i)
    if (shape[i] >= 0 && PyArray_DIMS(a)[i] != shape[i]) return NULL;
  return (const double*)PyArray_DATA(a);
}

/* the library arguments (lib_q (K,n), lib_F (13,K), M, wr) into lib; 0 and a TypeError
   if they do not fit */
static int td_get_lib(PyObject* const* args, td_lib* lib, const char* fn) {
  npy_intp s_lq[2] = {-1, TD_N}, s_lf[2] = {13, -1};
  lib->q = td_arr(args[0], 2, s_lq);
  lib->F = td_arr(args[1], 2, s_lf);
  lib->M = (int)PyLong_AsLong(args[2]);
  lib->wr = PyFloat_AsDouble(args[3]);
  if (PyErr_Occurred()) return 0;
  if (!lib->q || !lib->F || PyArray_DIMS((PyArrayObject*)args[0])[0]
                                != PyArray_DIMS((PyArrayObject*)args[1])[1]) {
    PyErr_Format(PyExc_TypeError, "%s: library arrays of the wrong type or shape", fn);
    return 0;
  }
  lib->K = (long)PyArray_DIMS((PyArrayObject*)args[0])[0];
  if (lib->M < 0 || lib->M > TD_MAXM || lib->M > lib->K) {
    PyErr_Format(PyExc_TypeError, "%s: nearest entries out of range", fn);
    return 0;
  }
  return 1;
}

/* the task's options (position_only, tol_p, tol_r, k, lam_min, leave) into t */
static int td_get_task(PyObject* const* args, td_task* t) {
  t->position_only = PyObject_IsTrue(args[0]);
  t->tol_p = PyFloat_AsDouble(args[1]);
  t->tol_r = PyFloat_AsDouble(args[2]);
  t->k = PyFloat_AsDouble(args[3]);
  t->lam_min = PyFloat_AsDouble(args[4]);
  t->leave = PyFloat_AsDouble(args[5]);
  return !PyErr_Occurred();
}

/* solve(targets (N,4,4), starts (N,n) or None, lib_q (K,n), lib_F (13,K), M, wr,
         configs (C,n), tool (4,4) or None, position_only, tol_p, tol_r, k, lam_min, leave,
         it_max, s_max, q (N,n) out,
         stats (N,5) out: ok, position and orientation residual, iterations, searches) */
static PyObject* py_solve(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 18) { PyErr_SetString(PyExc_TypeError, "solve: 18 arguments"); return NULL; }
  PyArrayObject* ta = (PyArrayObject*)args[0];
  if (Py_TYPE(args[0]) != &PyArray_Type || PyArray_NDIM(ta) != 3) {
    PyErr_SetString(PyExc_TypeError, "solve: targets"); return NULL;
  }
  npy_intp N = PyArray_DIMS(ta)[0];
  npy_intp s_t[3] = {N, 4, 4}, s_q[2] = {N, TD_N}, s_c[2] = {-1, TD_N}, s_4[2] = {4, 4};
  npy_intp s_v[2] = {N, 5};
  const double* Tt = td_arr(args[0], 3, s_t);
  const double* st = args[1] == Py_None ? NULL : td_arr(args[1], 2, s_q);
  const double* cf = td_arr(args[6], 2, s_c);
  const double* tool = args[7] == Py_None ? NULL : td_arr(args[7], 2, s_4);
  double* qo = (double*)td_arr(args[16], 2, s_q);
  double* so = (double*)td_arr(args[17], 2, s_v);
  if (!Tt || (args[1] != Py_None && !st) || !cf || (args[7] != Py_None && !tool) || !qo
      || !so) {
    PyErr_SetString(PyExc_TypeError, "solve: arrays of the wrong type or shape"); return NULL;
  }
  td_lib lib;
  if (!td_get_lib(args + 2, &lib, "solve")) return NULL;
  td_task t;
  t.tool = tool;
  if (!td_get_task(args + 8, &t)) return NULL;
  long it_max = PyLong_AsLong(args[14]), s_max = PyLong_AsLong(args[15]);
  npy_intp C = PyArray_DIMS((PyArrayObject*)args[6])[0];
  if (PyErr_Occurred()) return NULL;
  if (C < s_max - (st ? 1 : 0)) {
    PyErr_SetString(PyExc_TypeError, "solve: too few configs");
    return NULL;
  }
  Py_BEGIN_ALLOW_THREADS
  for (npy_intp k = 0; k < N; ++k) {
    long its, searches;
    double dp, dr;
    t.Tt = Tt + 16 * k;
    int ok = td_solve_one(&t, st ? st + TD_N * k : NULL, &lib, cf, (int)it_max, (int)s_max,
                          qo + TD_N * k, &its, &searches, &dp, &dr);
    double* row = so + 5 * k;
    row[0] = ok; row[1] = dp; row[2] = dr; row[3] = (double)its; row[4] = (double)searches;
  }
  Py_END_ALLOW_THREADS
  Py_RETURN_NONE;
}

/* 1 if T (row-major 4x4) is finite, its last row (0, 0, 0, 1) to 1e-9 and its rotation
   orthonormal to 1e-6 with determinant > 0: check_poses's tests */
static int td_pose_ok(const double* T) {
  double acc = 0.0;
  for (int i = 0; i < 16; ++i) acc += T[i] * 0.0;
  if (acc != 0.0) return 0;
  if (fabs(T[12]) + fabs(T[13]) + fabs(T[14]) + fabs(T[15] - 1.0) > 1e-9) return 0;
  for (int i = 0; i < 3; ++i)
    for (int j = i; j < 3; ++j) {
      double g = T[4 * i] * T[4 * j] + T[4 * i + 1] * T[4 * j + 1] + T[4 * i + 2] * T[4 * j + 2];
      if (fabs(g - (i == j ? 1.0 : 0.0)) > 1e-6) return 0;
    }
  double det = T[0] * (T[5] * T[10] - T[6] * T[9]) - T[1] * (T[4] * T[10] - T[6] * T[8])
               + T[2] * (T[4] * T[9] - T[5] * T[8]);
  return det >= 0;
}

/* solve1(target (4,4), lib_q, lib_F, M, wr, configs (C,n), position_only, tol_p, tol_r, k,
          lam_min, leave, it_max, s_max)
   -> (q (n,), ok, position residual, orientation residual, iterations, searches), the
   searches as solve's without a start; None (declined) unless target is an exact
   float64 C-contiguous ndarray passing check_poses's tests: the caller's general path
   then gives the documented error */
static PyObject* py_solve1(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 14) { PyErr_SetString(PyExc_TypeError, "solve1: 14 arguments"); return NULL; }
  npy_intp s_4[2] = {4, 4}, s_c[2] = {-1, TD_N};
  const double* T = td_arr(args[0], 2, s_4);
  if (T == NULL || !td_pose_ok(T)) Py_RETURN_NONE;
  const double* cf = td_arr(args[5], 2, s_c);
  if (cf == NULL) { PyErr_SetString(PyExc_TypeError, "solve1: configs"); return NULL; }
  td_lib lib;
  if (!td_get_lib(args + 1, &lib, "solve1")) return NULL;
  td_task t;
  t.Tt = T;
  t.tool = NULL;
  if (!td_get_task(args + 6, &t)) return NULL;
  long it_max = PyLong_AsLong(args[12]), s_max = PyLong_AsLong(args[13]);
  npy_intp C = PyArray_DIMS((PyArrayObject*)args[5])[0];
  if (PyErr_Occurred()) return NULL;
  if (C < s_max) { PyErr_SetString(PyExc_TypeError, "solve1: too few configs"); return NULL; }
  npy_intp dims[1] = {TD_N};
  PyObject* q = PyArray_SimpleNew(1, dims, NPY_DOUBLE);
  if (q == NULL) return NULL;
  long its, searches;
  double dp, dr;
  int ok;
  Py_BEGIN_ALLOW_THREADS
  ok = td_solve_one(&t, NULL, &lib, cf, (int)it_max, (int)s_max,
                    (double*)PyArray_DATA((PyArrayObject*)q), &its, &searches, &dp, &dr);
  Py_END_ALLOW_THREADS
  return Py_BuildValue("(NNddll)", q, PyBool_FromLong(ok), dp, dr, its, searches);
}
"""


def _cfloat(x: float) -> str:
    if np.isfinite(x):
        return repr(float(x))
    return "INFINITY" if x > 0 else "-INFINITY"


def source(robot: Robot, module: str) -> str:
    """The C source of ``robot``'s IK module named ``module``."""
    q = ca.SX.sym("q", robot.n)
    T, J = symbolic._tool_expr(robot, q)
    fn = ca.Function("td_fkjac_fn", [q], [ca.cse(ca.densify(T)), ca.cse(ca.densify(J))])
    cg = ca.CodeGenerator(module, {"with_header": False, "casadi_real": "double"})
    cg.add(fn)
    qlim = robot.qlim
    rev = [int(link.revolute) for link in robot.links]
    free = [int(r and not np.isfinite(lim).any()) for r, lim in zip(rev, qlim, strict=True)]
    driver = (
        _DRIVER.replace("@N@", str(robot.n))
        .replace("@FREE@", ", ".join(map(str, free)))
        .replace("@REV@", ", ".join(map(str, rev)))
        .replace("@LO@", ", ".join(_cfloat(x) for x in qlim[:, 0]))
        .replace("@HI@", ", ".join(_cfloat(x) for x in qlim[:, 1]))
        .replace("@SZW@", str(max(fn.sz_w(), 1)))
        .replace("@SZIW@", str(max(fn.sz_iw(), 1)))
        .replace("@SZARG@", str(max(fn.sz_arg(), 1)))
        .replace("@SZRES@", str(max(fn.sz_res(), 2)))
    )
    return "\n".join(
        (
            "#define PY_SSIZE_T_CLEAN\n#include <Python.h>\n"
            "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION\n#include <numpy/arrayobject.h>\n",
            cg.dump(),
            driver,
            "static PyMethodDef td_methods[] = {\n"
            '  {"solve", (PyCFunction)(void(*)(void))py_solve, METH_FASTCALL, NULL},\n'
            '  {"solve1", (PyCFunction)(void(*)(void))py_solve1, METH_FASTCALL, NULL},\n'
            "  {NULL, NULL, 0, NULL}\n};\n"
            f'static struct PyModuleDef td_module = {{PyModuleDef_HEAD_INIT, "{module}", NULL, -1, '
            "td_methods};\n"
            f"PyMODINIT_FUNC PyInit_{module}(void) {{\n"
            "  import_array();\n"
            "  return PyModule_Create(&td_module);\n}\n",
        )
    )


def module(robot: Robot) -> ModuleType | None:
    """``robot``'s compiled IK module, built (seconds) or loaded from the cache; or ``None``."""
    if native.disabled():
        return None
    return _module(robot)


@functools.lru_cache(maxsize=64)
def _module(robot: Robot) -> ModuleType | None:
    probe = source(robot, "ik_MODULE")
    name = "ik_" + hashlib.sha256(probe.encode()).hexdigest()[:16]
    return native.load_source(name, probe.replace("ik_MODULE", name))
