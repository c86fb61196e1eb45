/* The time law's composition q(t) = p(s(t)) in C: planners.topp.timelaw.compose's
 * compiled path.
 *
 * Compiled at first use into trajdyn's cache (trajdyn.native.load_source); without a
 * C compiler (or with TRAJDYN_NO_COMPILE) the NumPy code in planners/topp/timelaw.py
 * runs. The same sums of the same products, in another order (NumPy's matmul
 * blocks them): equal to round-off (tests/planners/test_timelaw_native.py).
 *
 * compose(P, d1, Q, n, m, c, piece, off, step, out)
 *   c (d1, Q, n): the path's PPoly coefficients (descending powers, scipy's layout);
 *   for each of the P time pieces: piece (int64, P) the path piece it lies on, off
 *   (P) the offset s0 - x[piece] of its start into that piece, step (P, m) the
 *   ascending coefficients in local time of s(tau) - s0. out (K, P, n), K = (m - 1)
 *   (d1 - 1) + 1: the composed pieces' coefficients, descending powers of tau.
 *   Per piece: p's Taylor coefficients at s0, T_k = sum_{j >= k} C(j, k) a_j off^(j - k)
 *   (a_j the path piece's ascending coefficients), then sum_k T_k step(tau)^k.
 *
 * cruise(N1, n, ss, x, ps, pss, lo, hi, on, sdd, lim)
 *   planners.topp.timelaw._cruise's gridpoint test, bit for bit (the same IEEE
 *   operations; NumPy's argmin takes the first minimum, as here): ss, x (N1), ps, pss
 *   (N1, n), lo, hi (n) the velocity bounds; out: on (N1) 1.0 where the gridpoint is on
 *   the velocity limit with a curve acceleration between its intervals' chords, sdd
 *   (N1) that acceleration (0 elsewhere), lim (N1) the limiting joint (as a double).
 */
/* the prelude (trajdyn/native_prelude.h) comes first: includes, get, release, VECTORIZE */

/* one time piece: Taylor coefficients tay (d1, n) of the path piece cp (its
 * coefficients at stride Q n, descending) at offset d, then acc (K, n) = sum_k tay[k]
 * step^k (ascending), pw (d1, K) the powers of step, dp (d1) the powers of d */
VECTORIZE static void piece(const double *restrict cp, Py_ssize_t stride, Py_ssize_t D,
                            Py_ssize_t n, Py_ssize_t m, Py_ssize_t K, const double *restrict binom,
                            double d, const double *restrict st, double *restrict dp,
                            double *restrict tay, double *restrict pw, double *restrict acc) {
    const Py_ssize_t d1 = D + 1;
    dp[0] = 1.0;
    for (Py_ssize_t j = 1; j <= D; j++) dp[j] = dp[j - 1] * d;
    for (Py_ssize_t i = 0; i < d1 * n; i++) tay[i] = 0.0;
    for (Py_ssize_t k = 0; k <= D; k++)
        for (Py_ssize_t j = k; j <= D; j++) {
            const double w = binom[k * d1 + j] * dp[j - k];
            const double *a = cp + (D - j) * stride;
            for (Py_ssize_t jn = 0; jn < n; jn++) tay[k * n + jn] += w * a[jn];
        }
    for (Py_ssize_t i = 0; i < d1 * K; i++) pw[i] = 0.0;
    pw[0] = 1.0;
    for (Py_ssize_t k = 1; k <= D; k++) {
        const double *prev = pw + (k - 1) * K;
        double *cur = pw + k * K;
        const Py_ssize_t len = (k - 1) * (m - 1) + 1;
        for (Py_ssize_t i = 0; i < m; i++) {
            const double si = st[i];
            for (Py_ssize_t a = 0; a < len; a++) cur[a + i] += prev[a] * si;
        }
    }
    for (Py_ssize_t i = 0; i < K * n; i++) acc[i] = 0.0;
    for (Py_ssize_t k = 0; k <= D; k++) {
        const double *pk = pw + k * K, *tk = tay + k * n;
        const Py_ssize_t len = k * (m - 1) + 1;
        for (Py_ssize_t i = 0; i < len; i++) {
            const double w = pk[i];
            double *ai = acc + i * n;
            for (Py_ssize_t jn = 0; jn < n; jn++) ai[jn] += w * tk[jn];
        }
    }
}

static PyObject *compose(PyObject *self, PyObject *args) {
    Py_ssize_t P, d1, Q, n, m;
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "nnnnnOOOOO", &P, &d1, &Q, &n, &m, &o[0], &o[1], &o[2], &o[3],
                          &o[4]))
        return NULL;
    if (d1 < 1 || m < 1 || P < 0 || Q < 1 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "_timelaw.compose: needs d1, m, Q >= 1");
        return NULL;
    }
    const Py_ssize_t D = d1 - 1, K = (m - 1) * D + 1;
    Py_buffer b[5];
    Py_buffer *all[5];
    Py_ssize_t sizes[5] = {d1 * Q * n, P, P, P * m, K * P * n};
    const char *names[5] = {"c", "piece", "off", "step", "out"};
    for (int i = 0; i < 5; i++) {
        if (get(o[i], &b[i], sizes[i], i == 1 ? 'q' : 'd', i == 4, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *c = b[0].buf, *off = b[2].buf, *step = b[3].buf;
    const int64_t *piece_idx = b[1].buf;
    double *out = b[4].buf;
    for (Py_ssize_t p = 0; p < P; p++) {
        if (piece_idx[p] < 0 || piece_idx[p] >= Q) {
            release(all, 5);
            PyErr_SetString(PyExc_ValueError, "_timelaw.compose: piece index out of range");
            return NULL;
        }
    }
    /* binom[k d1 + j] = C(j, k); pw (d1, K): step^k; tay (d1, n); acc (K, n); dp (d1) */
    double *work = malloc(sizeof(double) * (size_t)(d1 * d1 + d1 * K + d1 * n + K * n + d1));
    if (work == NULL) {
        release(all, 5);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    double *binom = work, *pw = binom + d1 * d1, *tay = pw + d1 * K, *acc = tay + d1 * n,
           *dp = acc + K * n;
    for (Py_ssize_t k = 0; k <= D; k++)
        for (Py_ssize_t j = 0; j <= D; j++) {
            double v = 0.0;
            if (j >= k) {
                v = 1.0;
                for (Py_ssize_t i = 1; i <= k; i++) v = v * (double)(j - k + i) / (double)i;
            }
            binom[k * d1 + j] = v;
        }
    for (Py_ssize_t p = 0; p < P; p++) {
        piece(c + piece_idx[p] * n, Q * n, D, n, m, K, binom, off[p], step + p * m, dp, tay,
              pw, acc);
        for (Py_ssize_t i = 0; i < K; i++)
            memcpy(out + ((K - 1 - i) * P + p) * n, acc + i * n, sizeof(double) * (size_t)n);
    }
    Py_END_ALLOW_THREADS
    free(work);
    release(all, 5);
    Py_RETURN_NONE;
}

static PyObject *cruise(PyObject *self, PyObject *args) {
    Py_ssize_t N1, n;
    PyObject *o[9];
    if (!PyArg_ParseTuple(args, "nnOOOOOOOOO", &N1, &n, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8]))
        return NULL;
    if (N1 < 2 || n < 1) {
        PyErr_SetString(PyExc_ValueError, "_timelaw.cruise: needs N1 >= 2, n >= 1");
        return NULL;
    }
    Py_buffer b[9];
    Py_buffer *all[9];
    Py_ssize_t sizes[9] = {N1, N1, N1 * n, N1 * n, n, n, N1, N1, N1};
    const char *names[9] = {"ss", "x", "ps", "pss", "lo", "hi", "on", "sdd", "lim"};
    for (int i = 0; i < 9; i++) {
        if (get(o[i], &b[i], sizes[i], 'd', i >= 6, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *ss = b[0].buf, *x = b[1].buf, *ps = b[2].buf, *pss = b[3].buf, *lo = b[4].buf,
                 *hi = b[5].buf;
    double *on = b[6].buf, *sdd = b[7].buf, *lim = b[8].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < N1; i++) {
        Py_ssize_t j = 0;
        double best = INFINITY;
        int first = 1;
        for (Py_ssize_t c = 0; c < n; c++) {
            const double p = ps[i * n + c];
            const double r = p > 0 ? hi[c] / p : (p < 0 ? lo[c] / p : INFINITY);
            if (first || r < best || (isnan(r) && !isnan(best))) {
                best = r;
                j = c;
                first = 0;
            }
        }
        const double xmax = best * best;
        int in = isfinite(xmax) && x[i] > 0 && x[i] >= xmax * (1 - 1e-5);
        double a = 0.0;
        if (in) {
            a = -pss[i * n + j] * x[i] / ps[i * n + j];
            if (!isfinite(a)) a = 0.0;
        }
        on[i] = in ? 1.0 : 0.0;
        sdd[i] = a;
        lim[i] = (double)j;
    }
    /* sdd between the chord slopes u of the two intervals at each gridpoint */
    for (Py_ssize_t i = 0; i < N1; i++) {
        const Py_ssize_t k0 = i > 0 ? i - 1 : 0, k1 = i < N1 - 1 ? i : N1 - 2;
        const double u0 = (x[k0 + 1] - x[k0]) / (2 * (ss[k0 + 1] - ss[k0]));
        const double u1 = (x[k1 + 1] - x[k1]) / (2 * (ss[k1 + 1] - ss[k1]));
        const double ul = u0 < u1 || isnan(u0) ? u0 : u1, uh = u0 > u1 || isnan(u0) ? u0 : u1;
        const double uln = isnan(u1) ? u1 : ul, uhn = isnan(u1) ? u1 : uh;
        const double tol = 1e-3 * (uhn - uln) + 1e-9 * (fabs(uln) + fabs(uhn) + 1e-12);
        if (on[i] != 0.0 && !(sdd[i] >= uln - tol && sdd[i] <= uhn + tol)) on[i] = 0.0;
    }
    Py_END_ALLOW_THREADS
    release(all, 9);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"compose", compose, METH_VARARGS, "q(t) = p(s(t)) piece by piece (see the source)."},
    {"cruise", cruise, METH_VARARGS, "The cruise test at the gridpoints (see the source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_timelaw", NULL, -1, methods};

PyMODINIT_FUNC PyInit__timelaw(void) { return PyModule_Create(&module); }
