/* The verifier's inner loops in C: planners.verification's compiled path.
 *
 * Compiled at first use into trajdyn's cache (trajdyn.native.load_source);
 * without a C compiler (or with TRAJDYN_NO_COMPILE) the NumPy code in
 * planners/verification/exact.py (torque_check) runs. Same quantities: ``reduce``
 * bit for bit (the same IEEE operations in the same order), ``sample`` to
 * round-off (Horner where NumPy uses a BLAS product);
 * tests/test_verification_native.py compares the two.
 *
 * sample(S, k, d1, P, n, g0t, h, piece, a0, a1, lin, vscale, theta, q, qd, qdd, qdf, sgn)
 *   Positions, velocities and accelerations at theta = a0 + (a1 - a0) lin[j] of
 *   S parts of pieces ``piece`` (int64, S): g0t (d1, P, n) ascending theta
 *   coefficients of the position, h (S) the parts' piece durations; out: theta
 *   (S, k), q, qd, qdd (S, k, n). With vscale (n) (friction; else length 0): sgn
 *   (S, n) the sign of the motion (the middle sample's velocity, 0 where within
 *   1e-12 vscale of rest) and qdf the velocity for one-sided friction (qd where
 *   its sign is the motion's, else sgn 1e-300).
 * ranges(P, d1, n, order, c, h, vmax, vmin, thmax, thmin, bmax, bmin)
 *   The ``order``-th time derivative of each piece as a polynomial g in theta = tau / h
 *   (g_m = perm(m + order, order) a_(m + order) h^m, a_j the coefficient of tau^j in
 *   c (d1, P, n), scipy's descending layout; h (P)): out (P, n) each, its larger and
 *   smaller end value and where (theta 1 where that end's is strictly so, else 0) and
 *   its Bernstein
 *   bounds on [0, 1] (b_i = sum_(k <= i) C(i, k) / C(d, k) g_k). Zero where order >
 *   d1 - 1. polynomials.piece_range's first step; to round-off (NumPy sums the
 *   Bernstein products by BLAS).
 * reduce(S, k, n, tau, inv_hi, inv_lo, inv_abs, r, ru, rb, best, arg, stage)
 *   stage 0: r = max(tau inv_hi, tau inv_lo) (S, k, n) only. Stage 1, from r
 *   (as the caller left it): ru (S, n) the largest r of each part, rb = ru +
 *   |second difference of tau|max inv_abs / 8, and per joint the largest r over
 *   all samples, best (n), at flat sample arg (int64 n; the first on ties).
 */
/* the prelude (trajdyn/native_prelude.h) comes first: includes, get, release, VECTORIZE */

/* out[j n + c] = sum_m e[m n + c] t[j]^m (m = 0..D; 0 where D < 0), Horner, all k
 * samples and n joints side by side (independent chains) */
VECTORIZE static void horner(const double *restrict e, Py_ssize_t D, Py_ssize_t k, Py_ssize_t n,
                             const double *restrict t, double *restrict out) {
    if (D < 0) {
        for (Py_ssize_t i = 0; i < k * n; i++) out[i] = 0.0;
        return;
    }
    for (Py_ssize_t j = 0; j < k; j++)
        for (Py_ssize_t c = 0; c < n; c++) out[j * n + c] = e[D * n + c];
    for (Py_ssize_t m = D - 1; m >= 0; m--)
        for (Py_ssize_t j = 0; j < k; j++) {
            const double tj = t[j];
            for (Py_ssize_t c = 0; c < n; c++) out[j * n + c] = out[j * n + c] * tj + e[m * n + c];
        }
}

/* theta derivatives to time derivatives: qd / h, qdd / h^2 */
VECTORIZE static void scale(double *restrict v, double *restrict a, Py_ssize_t m, double h,
                            double h2) {
    for (Py_ssize_t i = 0; i < m; i++) {
        v[i] /= h;
        a[i] /= h2;
    }
}

static double sgn(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

static PyObject *sample(PyObject *self, PyObject *args) {
    Py_ssize_t S, k, d1, P, n;
    PyObject *o[13];
    if (!PyArg_ParseTuple(args, "nnnnnOOOOOOOOOOOOO", &S, &k, &d1, &P, &n, &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12]))
        return NULL;
    Py_buffer b[13];
    Py_buffer *all[13];
    Py_ssize_t nv = PyObject_Length(o[6]);
    if (nv < 0) return NULL;
    int fric = nv > 0;
    Py_ssize_t sizes[13] = {d1 * P * n, S, S, S, S, k, fric ? n : 0, S * k, S * k * n, S * k * n,
                            S * k * n, fric ? S * k * n : 0, fric ? S * n : 0};
    const char *names[13] = {"g0t", "h", "piece", "a0", "a1", "lin", "vscale", "theta", "q", "qd",
                             "qdd", "qdf", "sgn"};
    if (d1 < 1 || k < 1) {
        PyErr_SetString(PyExc_ValueError, "_sampling.sample: d1 and k must be >= 1");
        return NULL;
    }
    for (int i = 0; i < 13; i++) {
        if (get(o[i], &b[i], sizes[i], i == 2 ? 'q' : 'd', i >= 7, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *g = b[0].buf, *h = b[1].buf, *a0 = b[3].buf, *a1 = b[4].buf, *lin = b[5].buf,
                 *vs = b[6].buf;
    const int64_t *piece = b[2].buf;
    double *th = b[7].buf, *q = b[8].buf, *qd = b[9].buf, *qdd = b[10].buf, *qdf = b[11].buf,
           *sg = b[12].buf;
    for (Py_ssize_t s = 0; s < S; s++) {
        if (piece[s] < 0 || piece[s] >= P) {
            release(all, 13);
            PyErr_SetString(PyExc_ValueError, "_sampling.sample: piece index out of range");
            return NULL;
        }
    }
    double *c0 = malloc(sizeof(double) * 3 * (size_t)(d1 * n));
    if (c0 == NULL) {
        release(all, 13);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    const Py_ssize_t D = d1 - 1, stride = P * n;
    double *c1 = c0 + d1 * n, *c2 = c1 + d1 * n;
    for (Py_ssize_t s = 0; s < S; s++) {
        const double *gp = g + piece[s] * n;
        const double hs = h[s], h2 = hs * hs, w = a1[s] - a0[s];
        /* the piece's coefficients [m][joint], and those of its first two derivatives */
        for (Py_ssize_t m = 0; m <= D; m++)
            for (Py_ssize_t c = 0; c < n; c++) {
                const double gm = gp[m * stride + c];
                c0[m * n + c] = gm;
                if (m >= 1) c1[(m - 1) * n + c] = (double)m * gm;
                if (m >= 2) c2[(m - 2) * n + c] = (double)(m * (m - 1)) * gm;
            }
        double *qs = q + s * k * n, *vs_ = qd + s * k * n, *as = qdd + s * k * n, *ts = th + s * k;
        for (Py_ssize_t j = 0; j < k; j++) ts[j] = a0[s] + w * lin[j];
        horner(c0, D, k, n, ts, qs);
        horner(c1, D - 1, k, n, ts, vs_);
        horner(c2, D - 2, k, n, ts, as);
        scale(vs_, as, k * n, hs, h2);
        if (fric) {
            const double *mid = qd + (s * k + k / 2) * n;
            for (Py_ssize_t c = 0; c < n; c++)
                sg[s * n + c] = fabs(mid[c]) > 1e-12 * vs[c] ? sgn(mid[c]) : 0.0;
            for (Py_ssize_t j = 0; j < k; j++)
                for (Py_ssize_t c = 0; c < n; c++) {
                    const Py_ssize_t i = (s * k + j) * n + c;
                    const double m = sg[s * n + c];
                    qdf[i] = sgn(qd[i]) == m ? qd[i] : m * 1e-300;
                }
        }
    }
    Py_END_ALLOW_THREADS
    free(c0);
    release(all, 13);
    Py_RETURN_NONE;
}

static PyObject *reduce(PyObject *self, PyObject *args) {
    Py_ssize_t S, k, n;
    int stage;
    PyObject *o[9];
    if (!PyArg_ParseTuple(args, "nnnOOOOOOOOOi", &S, &k, &n, &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &stage))
        return NULL;
    Py_buffer b[9];
    Py_buffer *all[9];
    Py_ssize_t sizes[9] = {S * k * n, n, n, n, S * k * n, S * n, S * n, n, n};
    const char *names[9] = {"tau", "inv_hi", "inv_lo", "inv_abs", "r", "ru", "rb", "best", "arg"};
    if (k < 3 || S < 1) {
        PyErr_SetString(PyExc_ValueError, "_sampling.reduce: needs k >= 3 and S >= 1");
        return NULL;
    }
    for (int i = 0; i < 9; i++) {
        if (get(o[i], &b[i], sizes[i], i == 8 ? 'q' : 'd', i >= 4, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *tau = b[0].buf, *ih = b[1].buf, *il = b[2].buf, *ia = b[3].buf;
    double *r = b[4].buf, *ru = b[5].buf, *rb = b[6].buf, *best = b[7].buf;
    int64_t *arg = b[8].buf;
    Py_BEGIN_ALLOW_THREADS
    if (stage == 0) {
        for (Py_ssize_t i = 0; i < S * k; i++)
            for (Py_ssize_t c = 0; c < n; c++) {
                const double x = tau[i * n + c], u = x * ih[c], l = x * il[c];
                r[i * n + c] = (u >= l || isnan(u)) ? u : l;
            }
    } else {
        for (Py_ssize_t c = 0; c < n; c++) {
            best[c] = r[c];
            arg[c] = 0;
        }
        for (Py_ssize_t s = 0; s < S; s++) {
            const double *ts = tau + s * k * n, *rs = r + s * k * n;
            for (Py_ssize_t c = 0; c < n; c++) {
                /* NaN propagates as in NumPy's max and argmax (the first NaN wins) */
                double mu = rs[c], md = 0.0;
                for (Py_ssize_t j = 1; j < k; j++) {
                    const double v = rs[j * n + c];
                    if (v > mu || (isnan(v) && !isnan(mu))) mu = v;
                }
                for (Py_ssize_t j = 0; j + 2 < k; j++) {
                    const double d = fabs(ts[(j + 2) * n + c] - 2.0 * ts[(j + 1) * n + c] + ts[j * n + c]);
                    if (j == 0 || d > md || (isnan(d) && !isnan(md))) md = d;
                }
                ru[s * n + c] = mu;
                rb[s * n + c] = mu + md * ia[c] / 8.0;
                for (Py_ssize_t j = 0; j < k; j++) {
                    const double v = rs[j * n + c];
                    if (!isnan(best[c]) && (v > best[c] || isnan(v))) {
                        best[c] = v;
                        arg[c] = s * k + j;
                    }
                }
            }
        }
    }
    Py_END_ALLOW_THREADS
    release(all, 9);
    Py_RETURN_NONE;
}

/* the ranges of all M = P n polynomials side by side (long independent loops over
 * the contiguous pieces and joints): g (d + 1, M) scratch, bi (M) scratch, w (d + 1,
 * d + 1) the Bernstein weights, row i: C(i, k) / C(d, k), perm (d + 1), hp (P) */
VECTORIZE static void all_ranges(const double *restrict c, Py_ssize_t D, Py_ssize_t r,
                                 Py_ssize_t P, Py_ssize_t n, const double *restrict h,
                                 const double *restrict perm, const double *restrict w,
                                 double *restrict hp, double *restrict g, double *restrict bi,
                                 double *restrict vmax, double *restrict vmin,
                                 double *restrict thmax, double *restrict thmin,
                                 double *restrict bmax, double *restrict bmin) {
    const Py_ssize_t d = D - r, M = P * n;
    for (Py_ssize_t p = 0; p < P; p++) hp[p] = 1.0;
    for (Py_ssize_t m = 0; m <= d; m++) {
        const double *a = c + (D - r - m) * M; /* coefficients of tau^(m + r) */
        double *gm = g + m * M;
        for (Py_ssize_t p = 0; p < P; p++) {
            const double f = perm[m] * hp[p];
            for (Py_ssize_t j = 0; j < n; j++) gm[p * n + j] = a[p * n + j] * f;
            hp[p] *= h[p];
        }
    }
    for (Py_ssize_t i = 0; i < M; i++) {
        bmax[i] = g[i];
        bmin[i] = g[i];
        bi[i] = g[i];
    }
    /* max and min propagate NaN, as NumPy's do */
    for (Py_ssize_t i = 1; i <= d; i++) {
        const double *wi = w + i * (d + 1);
        for (Py_ssize_t q = 0; q < M; q++) bi[q] = 0.0;
        for (Py_ssize_t k = 0; k <= i; k++) {
            const double wk = wi[k], *gk = g + k * M;
            for (Py_ssize_t q = 0; q < M; q++) bi[q] += wk * gk[q];
        }
        for (Py_ssize_t q = 0; q < M; q++) {
            const double v = bi[q];
            bmax[q] = (v > bmax[q] || isnan(v)) && !isnan(bmax[q]) ? v : bmax[q];
            bmin[q] = (v < bmin[q] || isnan(v)) && !isnan(bmin[q]) ? v : bmin[q];
        }
    }
    /* bi holds b_d = g(1) */
    for (Py_ssize_t q = 0; q < M; q++) {
        const double v0 = g[q], v1 = bi[q];
        const double nan_ = isnan(v0) || isnan(v1) ? NAN : 0.0;
        vmax[q] = (v0 > v1 ? v0 : v1) + nan_;
        vmin[q] = (v0 < v1 ? v0 : v1) + nan_;
        thmax[q] = v1 > v0 ? 1.0 : 0.0;
        thmin[q] = v1 < v0 ? 1.0 : 0.0;
    }
}

static PyObject *ranges(PyObject *self, PyObject *args) {
    Py_ssize_t P, d1, n, r;
    PyObject *o[8];
    if (!PyArg_ParseTuple(args, "nnnnOOOOOOOO", &P, &d1, &n, &r, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7]))
        return NULL;
    if (d1 < 1 || r < 0 || P < 0 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "_sampling.ranges: needs d1 >= 1, order >= 0");
        return NULL;
    }
    Py_buffer b[8];
    Py_buffer *all[8];
    Py_ssize_t sizes[8] = {d1 * P * n, P, P * n, P * n, P * n, P * n, P * n, P * n};
    const char *names[8] = {"c", "h", "vmax", "vmin", "thmax", "thmin", "bmax", "bmin"};
    for (int i = 0; i < 8; i++) {
        if (get(o[i], &b[i], sizes[i], 'd', i >= 2, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *c = b[0].buf, *h = b[1].buf;
    double *out[6];
    for (int i = 0; i < 6; i++) out[i] = b[i + 2].buf;
    const Py_ssize_t D = d1 - 1;
    if (r > D) {
        for (int i = 0; i < 6; i++)
            for (Py_ssize_t j = 0; j < P * n; j++) out[i][j] = 0.0;
        release(all, 8);
        Py_RETURN_NONE;
    }
    const Py_ssize_t d = D - r;
    const size_t work_n = (size_t)((d + 1) * (d + 1) + (d + 1) + P + (d + 2) * P * n);
    double *work = malloc(sizeof(double) * (work_n > 0 ? work_n : 1));
    if (work == NULL) {
        release(all, 8);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    double *w = work, *perm = w + (d + 1) * (d + 1), *hp = perm + (d + 1), *g = hp + P,
           *bi = g + (d + 1) * P * n;
    for (Py_ssize_t m = 0; m <= d; m++) {
        double v = 1.0;
        for (Py_ssize_t j = 0; j < r; j++) v *= (double)(m + r - j);
        perm[m] = v;
    }
    /* C(i, k) / C(d, k) from exact integer binomials, as polynomials._bernstein_matrix */
    for (Py_ssize_t i = 0; i <= d; i++)
        for (Py_ssize_t k = 0; k <= d; k++) {
            long long cik = 1, cdk = 1;
            for (Py_ssize_t j = 1; j <= k; j++) {
                cik = cik * (long long)(i - k + j) / (long long)j;
                cdk = cdk * (long long)(d - k + j) / (long long)j;
            }
            w[i * (d + 1) + k] = k <= i ? (double)cik / (double)cdk : 0.0;
        }
    all_ranges(c, D, r, P, n, h, perm, w, hp, g, bi, out[0], out[1], out[2], out[3],
               out[4], out[5]);
    Py_END_ALLOW_THREADS
    free(work);
    release(all, 8);
    Py_RETURN_NONE;
}

/* sampling.cubic_extrema(P, d1, n, c, x, qmin, qmax, smin, smax): planners.path's
 *   _cubic_extrema, the same operations bit for bit: c: d1*P*n (d1 <= 4 descending
 *   coefficients of each piece in the offset into it, missing leading ones 0), x: P+1
 *   breakpoints; per joint (n each, writable) the smallest and largest value over the
 *   pieces' starts, the roots of their derivative inside them and the path's end, and
 *   the s of each (the first in that order: piece starts, then each piece's first
 *   root, its second, the end; NaN wins, as numpy.argmin). */
static void arg_update(double v, double at, double *best, double *where, int *have, int lower) {
    if (!*have) {
        *best = v, *where = at, *have = 1;
        return;
    }
    if (isnan(*best)) return;
    if (isnan(v) || (lower ? v < *best : v > *best)) *best = v, *where = at;
}

static PyObject *cubic_extrema(PyObject *self, PyObject *args) {
    Py_ssize_t P, d1, n;
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "nnnOOOOOO", &P, &d1, &n, &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5]))
        return NULL;
    if (P < 1 || d1 < 1 || d1 > 4 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "_sampling.cubic_extrema: needs P >= 1, 1 <= d1 <= 4");
        return NULL;
    }
    Py_buffer b[6];
    Py_buffer *all[6];
    Py_ssize_t sizes[6] = {d1 * P * n, P + 1, n, n, n, n};
    const char *names[6] = {"c", "x", "qmin", "qmax", "smin", "smax"};
    for (int i = 0; i < 6; i++) {
        if (get(o[i], &b[i], sizes[i], 'd', i >= 2, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *c = b[0].buf, *x = b[1].buf;
    double *qmin = b[2].buf, *qmax = b[3].buf, *smin = b[4].buf, *smax = b[5].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < n; j++) {
        double lo = 0.0, hi = 0.0, slo = 0.0, shi = 0.0;
        int have_lo = 0, have_hi = 0;
        double cc[4];
        for (int r = 0; r < 3; r++) {
            for (Py_ssize_t p = 0; p < P; p++) {
                for (int k = 0; k < 4; k++) {
                    const Py_ssize_t row = k - (4 - d1);
                    cc[k] = row >= 0 ? c[(row * P + p) * n + j] : 0.0;
                }
                const double h = x[p + 1] - x[p];
                double d = 0.0;
                if (r > 0) {
                    const double A = 3.0 * cc[0], B = 2.0 * cc[1], C = cc[2];
                    const double disc = B * B - 4.0 * A * C;
                    const double sq = sqrt(disc >= 0 ? disc : NAN);
                    const double qq = -0.5 * (B + (B >= 0 ? 1.0 : -1.0) * sq);
                    if (r == 1)
                        d = A != 0 ? qq / A : (B != 0 ? -C / B : NAN);
                    else
                        d = A != 0 ? C / qq : NAN;
                    if (!(isfinite(d) && d >= 0 && d <= h)) d = 0.0;
                }
                const double v = ((cc[0] * d + cc[1]) * d + cc[2]) * d + cc[3];
                const double at = x[p] + d;
                arg_update(v, at, &lo, &slo, &have_lo, 1);
                arg_update(v, at, &hi, &shi, &have_hi, 0);
            }
        }
        for (int k = 0; k < 4; k++) {
            const Py_ssize_t row = k - (4 - d1);
            cc[k] = row >= 0 ? c[(row * P + P - 1) * n + j] : 0.0;
        }
        const double h = x[P] - x[P - 1];
        const double v = ((cc[0] * h + cc[1]) * h + cc[2]) * h + cc[3];
        arg_update(v, x[P], &lo, &slo, &have_lo, 1);
        arg_update(v, x[P], &hi, &shi, &have_hi, 0);
        qmin[j] = lo, qmax[j] = hi, smin[j] = slo, smax[j] = shi;
    }
    Py_END_ALLOW_THREADS
    release(all, 6);
    Py_RETURN_NONE;
}

/* sampling.velocity_bounds(P, d1, n, c, x, bmin, bmax, amax): per piece and joint
 *   (P*n writable each) the extreme Bernstein coefficients of the velocity's theta
 *   polynomial (polynomials.theta_coefficients(pp, 1), from pp.c: d1*P*n descending,
 *   breakpoints x: P+1) and its largest |coefficient|; the coefficients as
 *   _theta_coefficients builds them (bit for bit: h's powers by repeated products),
 *   the Bernstein sums in ascending order (NaN propagates). */
static PyObject *velocity_bounds(PyObject *self, PyObject *args) {
    Py_ssize_t P, d1, n;
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "nnnOOOOO", &P, &d1, &n, &o[0], &o[1], &o[2], &o[3], &o[4]))
        return NULL;
    if (P < 1 || d1 < 1 || d1 > 64 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "_sampling.velocity_bounds: needs P >= 1, 1 <= d1 <= 64");
        return NULL;
    }
    Py_buffer b[5];
    Py_buffer *all[5];
    Py_ssize_t sizes[5] = {d1 * P * n, P + 1, P * n, P * n, P * n};
    const char *names[5] = {"c", "x", "bmin", "bmax", "amax"};
    for (int i = 0; i < 5; i++) {
        if (get(o[i], &b[i], sizes[i], 'd', i >= 2, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *c = b[0].buf, *x = b[1].buf;
    double *bmin = b[2].buf, *bmax = b[3].buf, *amax = b[4].buf;
    const Py_ssize_t deg = d1 - 1, D = deg - 1; /* the velocity's degree in theta */
    if (deg < 1) {
        for (Py_ssize_t q = 0; q < P * n; q++) bmin[q] = bmax[q] = amax[q] = 0.0;
        release(all, 5);
        Py_RETURN_NONE;
    }
    double w[64 * 64], f[64], g[64];
    /* C(i, k) / C(D, k) from exact integer binomials, as polynomials._bernstein_matrix */
    for (Py_ssize_t i = 0; i <= D; i++)
        for (Py_ssize_t k = 0; k <= D; k++) {
            long long cik = 1, cdk = 1;
            for (Py_ssize_t j = 1; j <= k; j++) {
                cik = cik * (long long)(i - k + j) / (long long)j;
                cdk = cdk * (long long)(D - k + j) / (long long)j;
            }
            w[i * (D + 1) + k] = k <= i ? (double)cik / (double)cdk : 0.0;
        }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < P; p++) {
        const double h = x[p + 1] - x[p];
        double hp = 1.0;
        for (Py_ssize_t m = 0; m <= D; m++) {
            f[m] = (double)(m + 1) * hp; /* perm(m + 1, 1) h^m */
            hp *= h;
        }
        for (Py_ssize_t j = 0; j < n; j++) {
            double big = 0.0;
            for (Py_ssize_t m = 0; m <= D; m++) {
                /* the coefficient of tau^(m + 1): row deg - 1 - m of pp.c */
                g[m] = c[((deg - 1 - m) * P + p) * n + j] * f[m];
                const double a = fabs(g[m]);
                big = m == 0 ? a : ((a > big || isnan(a)) && !isnan(big) ? a : big);
            }
            double lo = 0.0, hi = 0.0;
            for (Py_ssize_t i = 0; i <= D; i++) {
                double v = 0.0;
                for (Py_ssize_t k = 0; k <= i; k++) v += w[i * (D + 1) + k] * g[k];
                if (i == 0) {
                    lo = hi = v;
                } else {
                    hi = (v > hi || isnan(v)) && !isnan(hi) ? v : hi;
                    lo = (v < lo || isnan(v)) && !isnan(lo) ? v : lo;
                }
            }
            bmin[p * n + j] = lo, bmax[p * n + j] = hi, amax[p * n + j] = big;
        }
    }
    Py_END_ALLOW_THREADS
    release(all, 5);
    Py_RETURN_NONE;
}

/* sampling.ppval(P, d1, n, M, c, x, s, out): scipy's PPoly(c, x)(s) with
 *   extrapolation, its arithmetic bit for bit (_ppoly.evaluate: the piece holding each
 *   point, x[i] <= s < x[i + 1], the last one closed, the first and last extended;
 *   the local power sum sum_k c[d1 - 1 - k] (s - x[i])^k with the power by repeated
 *   products; NaN for a NaN point): c: d1*P*n, x: P+1 ascending, s: M, out: M*n. */
static PyObject *ppval(PyObject *self, PyObject *args) {
    Py_ssize_t P, d1, n, M;
    PyObject *o[4];
    if (!PyArg_ParseTuple(args, "nnnnOOOO", &P, &d1, &n, &M, &o[0], &o[1], &o[2], &o[3]))
        return NULL;
    if (P < 1 || d1 < 1 || n < 0 || M < 0) {
        PyErr_SetString(PyExc_ValueError, "_sampling.ppval: needs P >= 1, d1 >= 1");
        return NULL;
    }
    Py_buffer b[4];
    Py_buffer *all[4];
    Py_ssize_t sizes[4] = {d1 * P * n, P + 1, M, M * n};
    const char *names[4] = {"c", "x", "s", "out"};
    for (int i = 0; i < 4; i++) {
        if (get(o[i], &b[i], sizes[i], 'd', i == 3, names[i]) < 0) {
            release(all, i);
            return NULL;
        }
        all[i] = &b[i];
    }
    const double *c = b[0].buf, *x = b[1].buf, *s = b[2].buf;
    double *out = b[3].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < M; i++) {
        const double v = s[i];
        Py_ssize_t ip;
        if (!(x[0] <= v && v <= x[P])) {
            if (v < x[0]) {
                ip = 0;
            } else if (v > x[P]) {
                ip = P - 1;
            } else { /* NaN */
                for (Py_ssize_t j = 0; j < n; j++) out[i * n + j] = NAN;
                continue;
            }
        } else if (v == x[P]) {
            ip = P - 1;
        } else { /* the last breakpoint <= v */
            Py_ssize_t lo = 0, hi = P - 1;
            while (lo < hi) {
                const Py_ssize_t mid = (lo + hi + 1) / 2;
                if (x[mid] <= v) lo = mid;
                else hi = mid - 1;
            }
            ip = lo;
        }
        const double d = v - x[ip];
        for (Py_ssize_t j = 0; j < n; j++) {
            double res = 0.0, z = 1.0;
            for (Py_ssize_t k = 0; k < d1; k++) {
                res = res + c[((d1 - 1 - k) * P + ip) * n + j] * z * 1.0;
                if (k < d1 - 1) z *= d;
            }
            out[i * n + j] = res;
        }
    }
    Py_END_ALLOW_THREADS
    release(all, 4);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"sample", sample, METH_VARARGS, "States at the torque samples (see the source)."},
    {"reduce", reduce, METH_VARARGS, "Utilisations and error bounds of the samples (see the source)."},
    {"ranges", ranges, METH_VARARGS, "End values and Bernstein bounds of each piece (see the source)."},
    {"cubic_extrema", cubic_extrema, METH_VARARGS, "planners.path's cubic extrema (see the source)."},
    {"ppval", ppval, METH_VARARGS, "scipy's PPoly evaluation (see the source)."},
    {"velocity_bounds", velocity_bounds, METH_VARARGS, "Bernstein bounds of the velocities (see the source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sampling", NULL, -1, methods};

PyMODINIT_FUNC PyInit__sampling(void) { return PyModule_Create(&module); }
