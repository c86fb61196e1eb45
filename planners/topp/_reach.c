/* TOPP-RA's two passes in C: planners.topp.passes.solve's compiled path.
 *
 * Compiled at first use into trajdyn's cache (trajdyn.native.load_source);
 * without a C compiler the NumPy implementation in planners/topp/passes.py
 * runs. Same problem, same
 * answer to round-off (tests/planners/test_planners_reach.py compares the two):
 *
 *   stage i (0..N-1): rows  LO[i,r] <= A[i,r] u + B[i,r] x <= HI[i,r],
 *                     0 <= x <= xmax[i],  x_{i+1} = x + d[i] u in K_{i+1}.
 *
 * Each row with A != 0 is a bound on u linear in x (an upper u-line
 * u <= P + Q x, a lower one u >= R + S x); rows with A == 0 bound x alone.
 * The controllable set K_i is the x-interval where
 * g(x) = min_upper(P + Q x) - max_lower(R + S x) >= 0 (K_{i+1}'s two lines
 * u <= (H - x) / d, u >= (L - x) / d included): g is concave and piecewise
 * linear, and Newton's method from each end of the x range lands on the
 * interval's ends, one active pair of lines at a time (as _newton_end, each
 * step the active pair's crossing itself).
 * The forward pass takes the largest u of each stage that keeps x_{i+1} in
 * K_{i+1}.
 *
 * reach.passes(A, B, LO, HI, xmax, d, x_start, x_end, x_out, K_out) -> (code, i)
 *   A, B, LO, HI: N*M float64 (row major), xmax: N+1, d: N (2 ds), all
 *   C-contiguous; x_out (N+1) and K_out ((N+1)*2) writable float64.
 *   code 0: solved; 1: stage i empty; 2: x_end above xmax[N]; 3: x_start
 *   outside K_0 (K_out filled).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>

#define TOL 1e-9
#define X_CAP 1e12

typedef struct {
    double *P, *Q, *R, *S; /* u-lines: up to M + 1 upper, M + 1 lower */
    int nu, nl;
} Lines;

/* g(x) and the active upper and lower line at x (their intercepts pu, pl and the
 * slope of g), ties broken for the direction of travel (side -1: the left
 * derivative of g, +1: the right one) */
static double active(const Lines *ln, double x, double side, double *slope, double *pu,
                     double *pl, double *up_val) {
    double best_u = INFINITY, qu = 0.0, cu = INFINITY, best_l = -INFINITY, sl = 0.0, cl = -INFINITY;
    for (int j = 0; j < ln->nu; j++) {
        double v = ln->P[j] + ln->Q[j] * x;
        if (v < best_u || (v == best_u && ln->Q[j] * side < qu * side)) {
            best_u = v;
            qu = ln->Q[j];
            cu = ln->P[j];
        }
    }
    for (int k = 0; k < ln->nl; k++) {
        double v = ln->R[k] + ln->S[k] * x;
        if (v > best_l || (v == best_l && ln->S[k] * side > sl * side)) {
            best_l = v;
            sl = ln->S[k];
            cl = ln->R[k];
        }
    }
    *slope = qu - sl;
    *pu = cu;
    *pl = cl;
    *up_val = best_u;
    return best_u - best_l;
}

/* Newton from x towards side (+1 up, -1 down) onto the nearest root of g; returns
 * +-inf (side * inf) when g stays negative all the way */
static double newton_end(const Lines *ln, double x, double side) {
    if (!isfinite(x)) return x;
    int iters = ln->nu + ln->nl + 2;
    for (int it = 0; it < iters; it++) {
        double slope, pu, pl, up;
        double g = active(ln, x, side, &slope, &pu, &pl, &up);
        if (!(g < -TOL * fmax(1.0, fabs(up)))) return x;
        /* the active pair's crossing, (pl - pu) / slope: x + (-g / slope) without the
         * cancellation of a far start (x = 1e12 where no velocity limit bounds x) */
        double next = (pl - pu) / slope;
        if (!(slope * side > 0) || !isfinite(next)) return side * INFINITY;
        x = next;
    }
    return x;
}

static int get(PyObject *o, Py_buffer *b, Py_ssize_t n, int writable, const char *name) {
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    /* float64 in native byte order: "d", or "=d" / "<d" / "@d" as some exporters say it */
    const char *f = b->format;
    int dbl = f != NULL && ((f[0] == 'd' && f[1] == 0)
                            || ((f[0] == '=' || f[0] == '@' || f[0] == '<') && f[1] == 'd' && f[2] == 0));
    if (b->itemsize != 8 || !dbl || b->len != n * 8) {
        PyBuffer_Release(b);
        PyErr_Format(PyExc_ValueError, "_reach: %s must be %zd contiguous float64", name, n);
        return -1;
    }
    return 0;
}

/* one row lo <= a u + b x <= hi of a stage: a u-line on each finite side (P + Q x
 * above, R + S x below), or with a == 0 a bound on x alone (an empty stage where
 * no x meets it) */
static inline void add_row(double a, double b, double lo, double hi, double *Pi, double *Qi,
                           double *Ri, double *Si, int *cu, int *cl, double *lo_x,
                           double *hi_x, int *empty) {
    if (a == 0.0) {
        if (b > 0) {
            *hi_x = fmin(*hi_x, hi / b);
            *lo_x = fmax(*lo_x, lo / b);
        } else if (b < 0) {
            *hi_x = fmin(*hi_x, lo / b);
            *lo_x = fmax(*lo_x, hi / b);
        } else if (lo > 0 || hi < 0) {
            *empty = 1;
        }
        return;
    }
    double inv = 1.0 / a, slope = -b * inv;
    double pu = (a > 0 ? hi : lo) * inv, pl = (a > 0 ? lo : hi) * inv;
    if (isfinite(pu)) {
        Pi[*cu] = pu;
        Qi[(*cu)++] = slope;
    }
    if (isfinite(pl)) {
        Ri[*cl] = pl;
        Si[(*cl)++] = slope;
    }
}

/* the lines of every stage from stage rows A, B, LO, HI (N, M) into buf (see core) */
static void stage_lines(Py_ssize_t N, Py_ssize_t M, const double *A, const double *B,
                        const double *LO, const double *HI, const double *xmax, double *buf,
                        int *nu) {
    double *P = buf, *Q = P + N * (M + 1), *R = Q + N * (M + 1), *S = R + N * (M + 1);
    double *xlo = S + N * (M + 1), *xhi = xlo + N;
    int *nl = nu + N;
    for (Py_ssize_t i = 0; i < N; i++) {
        double lo_x = 0.0, hi_x = fmin(xmax[i], X_CAP);
        int cu = 0, cl = 0, empty = 0;
        double *Pi = P + i * (M + 1), *Qi = Q + i * (M + 1), *Ri = R + i * (M + 1), *Si = S + i * (M + 1);
        for (Py_ssize_t r = 0; r < M; r++)
            add_row(A[i * M + r], B[i * M + r], LO[i * M + r], HI[i * M + r], Pi, Qi, Ri, Si,
                    &cu, &cl, &lo_x, &hi_x, &empty);
        nu[i] = cu;
        nl[i] = cl;
        xlo[i] = lo_x;
        xhi[i] = empty ? -INFINITY : hi_x;
    }
}

/* the passes on the lines of every stage in buf (4 N (M + 1) + 2 N doubles: P, Q, R, S
 * with M + 1 slots per stage, the stages' x ranges xlo, xhi; nu: 2 N ints, the upper
 * and lower lines' counts), xmax (N + 1), d (N): x into xo, the controllable sets
 * into K; returns the code (see the top), the stage in *where_out */
static long core(Py_ssize_t N, Py_ssize_t M, const double *xmax, const double *d,
                 double x_start, double x_end, double *xo, double *K, double *buf, int *nu,
                 long *where_out) {
    long code = 0, where = 0;
    double *P = buf, *Q = P + N * (M + 1), *R = Q + N * (M + 1), *S = R + N * (M + 1);
    double *xlo = S + N * (M + 1), *xhi = xlo + N;
    int *nl = nu + N;
    if (!(x_end <= xmax[N] * (1 + TOL) + TOL)) {
        code = 2;
    } else {
        double L = x_end, H = x_end;
        K[2 * N] = L;
        K[2 * N + 1] = H;
        for (Py_ssize_t i = N - 1; i >= 0; i--) {
            double *Pi = P + i * (M + 1), *Qi = Q + i * (M + 1), *Ri = R + i * (M + 1), *Si = S + i * (M + 1);
            int cu = nu[i], cl = nl[i];
            /* K_{i+1}: u <= (H - x) / d and u >= (L - x) / d */
            double inv_d = 1.0 / d[i];
            Pi[cu] = H * inv_d;
            Qi[cu] = -inv_d;
            Ri[cl] = L * inv_d;
            Si[cl] = -inv_d;
            Lines ln = {Pi, Qi, Ri, Si, cu + 1, cl + 1};
            double hi_i = xhi[i] < xlo[i] ? -INFINITY : newton_end(&ln, xhi[i], -1.0);
            double lo_i = newton_end(&ln, xlo[i], 1.0);
            if (lo_i > hi_i) {
                if (!isfinite(hi_i) || !isfinite(lo_i) || lo_i - hi_i > TOL * fmax(1.0, fabs(hi_i))) {
                    code = 1;
                    where = (long)i;
                    break;
                }
                lo_i = hi_i;
            }
            L = fmax(lo_i, 0.0);
            H = hi_i;
            K[2 * i] = L;
            K[2 * i + 1] = H;
        }
        if (code == 0 && !(K[0] * (1 - TOL) - TOL <= x_start && x_start <= K[1] * (1 + TOL) + TOL))
            code = 3;
        if (code == 0) {
            double xi = fmin(fmax(x_start, K[0]), K[1]);
            xo[0] = xi;
            for (Py_ssize_t i = 0; i < N; i++) {
                double *Pi = P + i * (M + 1), *Qi = Q + i * (M + 1);
                double lo_n = K[2 * (i + 1)], hi_n = K[2 * (i + 1) + 1];
                double u = (hi_n - xi) / d[i];
                for (int j = 0; j < nu[i]; j++) {
                    double v = xi * Qi[j] + Pi[j];
                    if (v < u) u = v;
                }
                double xn = xi + d[i] * u;
                xi = xn < lo_n ? lo_n : (xn > hi_n ? hi_n : xn);
                xo[i + 1] = xi;
            }
        }
    }
    *where_out = where;
    return code;
}

static PyObject *passes(PyObject *self, PyObject *args) {
    PyObject *oA, *oB, *oLO, *oHI, *oxm, *od, *ox, *oK;
    double x_start, x_end;
    Py_ssize_t N, M;
    if (!PyArg_ParseTuple(args, "nnOOOOOOddOO", &N, &M, &oA, &oB, &oLO, &oHI, &oxm, &od, &x_start,
                          &x_end, &ox, &oK))
        return NULL;
    if (N < 1 || M < 0) {
        PyErr_SetString(PyExc_ValueError, "_reach.passes: N >= 1, M >= 0");
        return NULL;
    }
    Py_buffer bA, bB, bLO, bHI, bxm, bd, bx, bK;
    int got = 0;
    if (get(oA, &bA, N * M, 0, "A") == 0) got++;
    if (got == 1 && get(oB, &bB, N * M, 0, "B") == 0) got++;
    if (got == 2 && get(oLO, &bLO, N * M, 0, "LO") == 0) got++;
    if (got == 3 && get(oHI, &bHI, N * M, 0, "HI") == 0) got++;
    if (got == 4 && get(oxm, &bxm, N + 1, 0, "xmax") == 0) got++;
    if (got == 5 && get(od, &bd, N, 0, "d") == 0) got++;
    if (got == 6 && get(ox, &bx, N + 1, 1, "x_out") == 0) got++;
    if (got == 7 && get(oK, &bK, 2 * (N + 1), 1, "K_out") == 0) got++;
    Py_buffer *all[8] = {&bA, &bB, &bLO, &bHI, &bxm, &bd, &bx, &bK};
    if (got < 8) {
        for (int k = 0; k < got; k++) PyBuffer_Release(all[k]);
        return NULL;
    }
    const double *A = bA.buf, *B = bB.buf, *LO = bLO.buf, *HI = bHI.buf, *xmax = bxm.buf, *d = bd.buf;
    double *xo = bx.buf, *K = bK.buf;
    long code = 0, where = 0;
    /* per stage: its u-lines (M slots each side; K's line is added in the pass) and
     * its x range from the velocity bound and the rows without u */
    double *buf = malloc(sizeof(double) * (size_t)(4 * N * (M + 1) + 2 * N));
    int *nu = malloc(sizeof(int) * (size_t)(2 * N));
    if (buf == NULL || nu == NULL) {
        free(buf);
        free(nu);
        for (int k = 0; k < 8; k++) PyBuffer_Release(all[k]);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    stage_lines(N, M, A, B, LO, HI, xmax, buf, nu);
    code = core(N, M, xmax, d, x_start, x_end, xo, K, buf, nu, &where);
    Py_END_ALLOW_THREADS
    free(buf);
    free(nu);
    for (int k = 0; k < 8; k++) PyBuffer_Release(all[k]);
    return Py_BuildValue("ll", code, where);
}

/* reach.rows(N, m, interp, gp, a, b, lo, hi, lo_in, hi_in, xmax, x_start, x_end, x_out,
 * K_out) -> (code, i): the passes from each gridpoint's rows (N + 1, m) rather than the
 * stages' (passes.solve's own assembly, here: stage i holds gridpoint i's rows and, with
 * interp, gridpoint i + 1's as a + d b, b, lo_in, hi_in with d = 2 (gp[i+1] - gp[i]);
 * the same IEEE operations as NumPy's). Code 4: a or b not finite or a bound NaN
 * (i: which array, in the order a, b, lo, hi, lo_in, hi_in, xmax); nothing solved. */
static PyObject *rows(PyObject *self, PyObject *args) {
    PyObject *o[12];
    double x_start, x_end;
    Py_ssize_t N, m;
    int interp;
    if (!PyArg_ParseTuple(args, "nniOOOOOOOOddOO", &N, &m, &interp, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &x_start, &x_end, &o[8], &o[9]))
        return NULL;
    if (N < 1 || m < 0) {
        PyErr_SetString(PyExc_ValueError, "_reach.rows: N >= 1, m >= 0");
        return NULL;
    }
    const Py_ssize_t N1 = N + 1, M = interp ? 2 * m : m;
    Py_ssize_t sizes[10] = {N1, N1 * m, N1 * m, N1 * m, N1 * m, N1 * m, N1 * m, N1, N1, 2 * N1};
    const char *names[10] = {"gp", "a", "b", "lo", "hi", "lo_in", "hi_in", "xmax", "x_out", "K_out"};
    Py_buffer bf[10];
    Py_buffer *all[10];
    for (int k = 0; k < 10; k++) {
        if (get(o[k], &bf[k], sizes[k], k >= 8, names[k]) < 0) {
            for (int j = 0; j < k; j++) PyBuffer_Release(all[j]);
            return NULL;
        }
        all[k] = &bf[k];
    }
    const double *gp = bf[0].buf, *a = bf[1].buf, *b = bf[2].buf, *lo = bf[3].buf,
                 *hi = bf[4].buf, *lo_in = bf[5].buf, *hi_in = bf[6].buf, *xmax = bf[7].buf;
    double *xo = bf[8].buf, *K = bf[9].buf;
    long code = 0, where = 0;
    /* the checks of passes.solve, in its order */
    const double *chk[7] = {a, b, lo, hi, lo_in, hi_in, xmax};
    const Py_ssize_t len[7] = {N1 * m, N1 * m, N1 * m, N1 * m, N1 * m, N1 * m, N1};
    for (int k = 0; k < 7 && code == 0; k++)
        for (Py_ssize_t j = 0; j < len[k]; j++)
            if (k < 2 ? !isfinite(chk[k][j]) : isnan(chk[k][j])) {
                code = 4;
                where = k;
                break;
            }
    if (code == 4) {
        for (int k = 0; k < 10; k++) PyBuffer_Release(all[k]);
        return Py_BuildValue("ll", code, where);
    }
    const Py_ssize_t Ms = M > 0 ? M : 1;
    double *d = malloc(sizeof(double) * (size_t)N);
    double *buf = malloc(sizeof(double) * (size_t)(4 * N * (Ms + 1) + 2 * N));
    int *nu = malloc(sizeof(int) * (size_t)(2 * N));
    if (d == NULL || buf == NULL || nu == NULL) {
        free(d);
        free(buf);
        free(nu);
        for (int k = 0; k < 10; k++) PyBuffer_Release(all[k]);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    /* stage i's rows straight from the gridpoints' (stage_lines on the stage rows they
     * stand for: the same values in the same order) */
    double *P = buf, *Q = P + N * (Ms + 1), *R = Q + N * (Ms + 1), *S = R + N * (Ms + 1);
    double *xlo = S + N * (Ms + 1), *xhi = xlo + N;
    int *nl = nu + N;
    for (Py_ssize_t i = 0; i < N; i++) {
        d[i] = 2.0 * (gp[i + 1] - gp[i]);
        double lo_x = 0.0, hi_x = fmin(xmax[i], X_CAP);
        int cu = 0, cl = 0, empty = 0;
        double *Pi = P + i * (Ms + 1), *Qi = Q + i * (Ms + 1), *Ri = R + i * (Ms + 1),
               *Si = S + i * (Ms + 1);
        for (Py_ssize_t r = 0; r < m; r++) {
            const Py_ssize_t j = i * m + r;
            add_row(a[j], b[j], lo[j], hi[j], Pi, Qi, Ri, Si, &cu, &cl, &lo_x, &hi_x, &empty);
        }
        if (interp)
            for (Py_ssize_t r = 0; r < m; r++) {
                const Py_ssize_t j = (i + 1) * m + r;
                const double db = d[i] * b[j];
                add_row(a[j] + db, b[j], lo_in[j], hi_in[j], Pi, Qi, Ri, Si, &cu, &cl, &lo_x,
                        &hi_x, &empty);
            }
        nu[i] = cu;
        nl[i] = cl;
        xlo[i] = lo_x;
        xhi[i] = empty ? -INFINITY : hi_x;
    }
    code = core(N, Ms, xmax, d, x_start, x_end, xo, K, buf, nu, &where);
    Py_END_ALLOW_THREADS
    free(d);
    free(buf);
    free(nu);
    for (int k = 0; k < 10; k++) PyBuffer_Release(all[k]);
    return Py_BuildValue("ll", code, where);
}

/* np.minimum's NaN propagation */
static double min_nan(double a, double b) { return (isnan(a) || isnan(b)) ? NAN : (a < b ? a : b); }

/* reach.between(N, n, xm, ps_in, lo, hi, rows, vmargin, out): second_order._between's
 *   loop; xm: N+1, ps_in: N*3*n (p' at each interval's quarter points), lo, hi:
 *   rows*n, the velocity bounds of each interval (rows N) or of all (rows 1), out: N+1
 *   writable; the same operations as the NumPy version, interval by interval. */
static PyObject *between(PyObject *self, PyObject *args) {
    PyObject *oxm, *ops, *olo, *ohi, *oout;
    Py_ssize_t N, n, rows_lh;
    double vmargin;
    if (!PyArg_ParseTuple(args, "nnOOOOndO", &N, &n, &oxm, &ops, &olo, &ohi, &rows_lh, &vmargin,
                          &oout))
        return NULL;
    if (N < 1 || n < 1 || (rows_lh != 1 && rows_lh != N)) {
        PyErr_SetString(PyExc_ValueError, "_reach.between: N >= 1, n >= 1, rows 1 or N");
        return NULL;
    }
    Py_buffer bxm, bps, blo, bhi, bout;
    int got = 0;
    if (get(oxm, &bxm, N + 1, 0, "xm") == 0) got++;
    if (got == 1 && get(ops, &bps, N * 3 * n, 0, "ps_in") == 0) got++;
    if (got == 2 && get(olo, &blo, rows_lh * n, 0, "lo") == 0) got++;
    if (got == 3 && get(ohi, &bhi, rows_lh * n, 0, "hi") == 0) got++;
    if (got == 4 && get(oout, &bout, N + 1, 1, "out") == 0) got++;
    Py_buffer *all[5] = {&bxm, &bps, &blo, &bhi, &bout};
    if (got < 5) {
        for (int k = 0; k < got; k++) PyBuffer_Release(all[k]);
        return NULL;
    }
    const double *xm = bxm.buf, *ps = bps.buf, *lo = blo.buf, *hi = bhi.buf;
    const Py_ssize_t row = rows_lh == 1 ? 0 : n; /* the stride of lo, hi per interval */
    double *out = bout.buf;
    static const double lam[3] = {0.25, 0.5, 0.75};
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i <= N; i++) out[i] = xm[i];
    for (Py_ssize_t i = 0; i < N; i++) {
        double phi = NAN, cap = INFINITY;
        for (int q = 0; q < 3; q++) {
            double bq = INFINITY;
            const double *p = ps + (i * 3 + q) * n;
            for (Py_ssize_t j = 0; j < n; j++) {
                if (p[j] == 0.0) continue;
                double v = (p[j] > 0 ? hi[i * row + j] : -lo[i * row + j]) * vmargin;
                double r = v * v / (p[j] * p[j]);
                if (r < bq) bq = r;
            }
            double xl = xm[i] * (1 - lam[q]) + xm[i + 1] * lam[q];
            double ratio = isfinite(xl) ? xl / bq : INFINITY;
            if (!isnan(ratio) && (isnan(phi) || ratio > phi)) phi = ratio;
            if (bq < cap) cap = bq;
        }
        int finite = isfinite(phi);
        if (finite && phi < 1.0) phi = 1.0;
        double safe = finite ? phi : 1.0;
        double a0 = finite ? xm[i] / safe : -INFINITY, a1 = finite ? xm[i + 1] / safe : -INFINITY;
        double b0 = min_nan(xm[i], cap), b1 = min_nan(xm[i + 1], cap);
        double low = min_nan(xm[i], xm[i + 1]);
        double r0 = xm[i] <= 4 * low ? b0 / xm[i] : INFINITY;
        double r1 = xm[i + 1] <= 4 * low ? b1 / xm[i + 1] : INFINITY;
        int use_a = finite && (1.0 / safe >= min_nan(r0, r1));
        double e0 = use_a ? a0 : b0, e1 = use_a ? a1 : b1;
        out[i] = min_nan(out[i], e0);
        out[i + 1] = min_nan(out[i + 1], e1);
    }
    Py_END_ALLOW_THREADS
    for (int k = 0; k < 5; k++) PyBuffer_Release(all[k]);
    Py_RETURN_NONE;
}

/* np.maximum's and np.minimum's NaN propagation */
static double max_nan(double a, double b) { return (isnan(a) || isnan(b)) ? NAN : (a > b ? a : b); }

/* reach.sides(N1, n, ps, G, c_pos, c_neg, c_hi, c_lo, c_hi_in, c_lo_in):
 *   coefficients._coulomb_sides' selection, the same operations as its NumPy:
 *   ps, G: N1*n (p' and gravity at the gridpoints, N1 >= 2), c_pos, c_neg: n (the
 *   Coulomb friction just above and below zero velocity); c_hi, c_lo (the rows
 *   leaving each gridpoint) and c_hi_in, c_lo_in (arriving): N1*n writable. A
 *   joint's sign at a gridpoint is 0 where |p'| <= 1e-9 of its largest |p'|; an
 *   interval's direction that of an end with a sign (both ends signed alike, or
 *   one of them 0), else either (the worse of c_pos, c_neg). */
static PyObject *sides(PyObject *self, PyObject *args) {
    PyObject *o[8];
    Py_ssize_t N1, n;
    if (!PyArg_ParseTuple(args, "nnOOOOOOOO", &N1, &n, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7]))
        return NULL;
    if (N1 < 2 || n < 1) {
        PyErr_SetString(PyExc_ValueError, "_reach.sides: N1 >= 2, n >= 1");
        return NULL;
    }
    static const char *names[8] = {"ps", "G", "c_pos", "c_neg", "c_hi", "c_lo", "c_hi_in", "c_lo_in"};
    Py_buffer b[8];
    int got = 0;
    for (; got < 8; got++) {
        Py_ssize_t len = (got == 2 || got == 3) ? n : N1 * n;
        if (get(o[got], &b[got], len, got >= 4, names[got]) < 0) break;
    }
    if (got < 8) {
        for (int k = 0; k < got; k++) PyBuffer_Release(&b[k]);
        return NULL;
    }
    const double *ps = b[0].buf, *G = b[1].buf, *cp = b[2].buf, *cn = b[3].buf;
    double *hi = b[4].buf, *lo = b[5].buf, *hi_in = b[6].buf, *lo_in = b[7].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < n; j++) {
        double scale = 0.0;
        int first = 1;
        for (Py_ssize_t i = 0; i < N1; i++) {
            double v = fabs(ps[i * n + j]);
            scale = first ? v : max_nan(scale, v);
            first = 0;
        }
        double thr = 1e-9 * (scale + 1e-300);
        double up_either = max_nan(cp[j], cn[j]), dn_either = min_nan(cp[j], cn[j]);
        double s0 = 0.0;
        for (Py_ssize_t i = 0; i < N1; i++) {
            double p = ps[i * n + j];
            double s1 = fabs(p) <= thr ? 0.0 : (p > 0 ? 1.0 : (p < 0 ? -1.0 : (isnan(p) ? NAN : 0.0)));
            if (i > 0) {
                int both = (s0 * s1 < 0) || (s0 == 0 && s1 == 0);
                double side = both ? 0.0 : (s0 != 0 ? s0 : s1);
                double up = side > 0 ? cp[j] : (side < 0 ? cn[j] : up_either);
                double dn = side > 0 ? cp[j] : (side < 0 ? cn[j] : dn_either);
                Py_ssize_t k = (i - 1) * n + j;
                hi[k] = G[k] + up;
                lo[k] = G[k] + dn;
                hi_in[k + n] = G[k + n] + up;
                lo_in[k + n] = G[k + n] + dn;
            }
            s0 = s1;
        }
        Py_ssize_t last = (N1 - 1) * n + j;
        hi[last] = hi_in[last];
        lo[last] = lo_in[last];
        hi_in[j] = hi[j];
        lo_in[j] = lo[j];
    }
    Py_END_ALLOW_THREADS
    for (int k = 0; k < 8; k++) PyBuffer_Release(&b[k]);
    Py_RETURN_NONE;
}

/* reach.xmax(N1, n, ps, lo, hi, rows, out): second_order._xmax, the same operations
 *   bit for bit: ps: N1*n (p' at the gridpoints), lo, hi: rows*n velocity bounds (rows
 *   1: the same at every gridpoint, or N1), out: N1 writable, per gridpoint the square
 *   of the smallest hi / p' (p' > 0) or lo / p' (p' < 0) over the joints (inf where
 *   p' = 0 for all; NaN propagates as numpy.minimum). */
static PyObject *xmax(PyObject *self, PyObject *args) {
    PyObject *o[4];
    Py_ssize_t N1, n, rows_lh;
    if (!PyArg_ParseTuple(args, "nnOOOnO", &N1, &n, &o[0], &o[1], &o[2], &rows_lh, &o[3]))
        return NULL;
    if (N1 < 1 || n < 1 || (rows_lh != 1 && rows_lh != N1)) {
        PyErr_SetString(PyExc_ValueError, "_reach.xmax: N1 >= 1, n >= 1, rows 1 or N1");
        return NULL;
    }
    static const char *names[4] = {"ps", "lo", "hi", "out"};
    Py_ssize_t sizes[4] = {N1 * n, rows_lh * n, rows_lh * n, N1};
    Py_buffer b[4];
    int got = 0;
    for (; got < 4; got++)
        if (get(o[got], &b[got], sizes[got], got == 3, names[got]) < 0) break;
    if (got < 4) {
        for (int k = 0; k < got; k++) PyBuffer_Release(&b[k]);
        return NULL;
    }
    const double *ps = b[0].buf, *lo = b[1].buf, *hi = b[2].buf;
    double *out = b[3].buf;
    const Py_ssize_t row = rows_lh == 1 ? 0 : n;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < N1; i++) {
        double m = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) {
            const double p = ps[i * n + j];
            const double r = p > 0 ? hi[i * row + j] / p : (p < 0 ? lo[i * row + j] / p : INFINITY);
            m = j == 0 ? r : min_nan(m, r);
        }
        out[i] = m * m;
    }
    Py_END_ALLOW_THREADS
    for (int k = 0; k < 4; k++) PyBuffer_Release(&b[k]);
    Py_RETURN_NONE;
}

/* reach.torque_rows(N1, n, rows, lo, hi, margin, share, floor, c_hi, c_lo, c_hi_in,
 *   c_lo_in, b, beta, x0, sx, b_up, b_lo, L, H, L_in, H_in): second_order's torque
 *   rows, the same operations bit for bit (NaN propagating as numpy.minimum and
 *   numpy.maximum). lo, hi: rows*n torque bounds (rows 1 or N1); with margin > 0 moved
 *   inside as _torque_margin does (share = margin / _HEADROOM_FULL, floor =
 *   _HEADROOM_FLOOR) to tlo, thi. c_*, b, beta: N1*n coefficients. x0: the viscous
 *   tangent points (N1), or empty for the first pass; sx: sqrt(max(x_max, 1e-300))
 *   (N1) for the chord, or empty (no chord). Out (N1*n each): L = tlo - c_lo,
 *   H = thi - c_hi, L_in = tlo - c_lo_in, H_in = thi - c_hi_in, with x0 the c terms
 *   and b_up, b_lo (else empty) those of _viscous_rows. */
static PyObject *torque_rows(PyObject *self, PyObject *args) {
    PyObject *o[18];
    Py_ssize_t N1, n, rows_lh;
    double margin, share, floor_;
    if (!PyArg_ParseTuple(args, "nnnOOdddOOOOOOOOOOOOOO", &N1, &n, &rows_lh, &o[0], &o[1],
                          &margin, &share, &floor_, &o[2], &o[3], &o[4], &o[5], &o[6], &o[7],
                          &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15]))
        return NULL;
    if (N1 < 1 || n < 1 || (rows_lh != 1 && rows_lh != N1)) {
        PyErr_SetString(PyExc_ValueError, "_reach.torque_rows: N1 >= 1, n >= 1, rows 1 or N1");
        return NULL;
    }
    /* x0 and sx may be empty: their lengths decide */
    Py_buffer probe;
    Py_ssize_t len_x0 = 0, len_sx = 0;
    for (int k = 8; k <= 9; k++) {
        if (PyObject_GetBuffer(o[k], &probe, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
        Py_ssize_t len = probe.len / 8;
        PyBuffer_Release(&probe);
        if (k == 8) len_x0 = len; else len_sx = len;
    }
    const int viscous = len_x0 > 0;
    if ((len_x0 != 0 && len_x0 != N1) || (len_sx != 0 && len_sx != N1)) {
        PyErr_SetString(PyExc_ValueError, "_reach.torque_rows: x0 and sx: N1 or empty");
        return NULL;
    }
    static const char *names[16] = {"lo", "hi", "c_hi", "c_lo", "c_hi_in", "c_lo_in", "b",
                                    "beta", "x0", "sx", "b_up", "b_lo", "L", "H", "L_in", "H_in"};
    Py_ssize_t sizes[16] = {rows_lh * n, rows_lh * n, N1 * n, N1 * n, N1 * n, N1 * n, N1 * n,
                            N1 * n, len_x0, len_sx, viscous ? N1 * n : 0, viscous ? N1 * n : 0,
                            N1 * n, N1 * n, N1 * n, N1 * n};
    Py_buffer bf[16];
    int got = 0;
    for (; got < 16; got++)
        if (get(o[got], &bf[got], sizes[got], got >= 10, names[got]) < 0) break;
    if (got < 16) {
        for (int k = 0; k < got; k++) PyBuffer_Release(&bf[k]);
        return NULL;
    }
    const double *lo = bf[0].buf, *hi = bf[1].buf, *c_hi = bf[2].buf, *c_lo = bf[3].buf,
                 *c_hi_in = bf[4].buf, *c_lo_in = bf[5].buf, *b = bf[6].buf, *beta = bf[7].buf,
                 *x0 = bf[8].buf, *sx = bf[9].buf;
    double *b_up = bf[10].buf, *b_lo = bf[11].buf, *L = bf[12].buf, *H = bf[13].buf,
           *L_in = bf[14].buf, *H_in = bf[15].buf;
    const Py_ssize_t row = rows_lh == 1 ? 0 : n;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < N1; i++) {
        const double r0 = viscous ? sqrt(x0[i]) : 0.0;
        for (Py_ssize_t j = 0; j < n; j++) {
            const Py_ssize_t k = i * n + j;
            const double l = lo[i * row + j], h = hi[i * row + j];
            double tlo = l, thi = h;
            if (margin != 0.0) {
                const double up = max_nan(c_hi[k], c_hi_in[k]), dn = min_nan(c_lo[k], c_lo_in[k]);
                const double m_hi = min_nan(margin * h, share * max_nan(h - up, floor_ * h));
                const double m_lo = min_nan(-margin * l, share * max_nan(dn - l, -floor_ * l));
                tlo = l + m_lo;
                thi = h - m_hi;
            }
            double chi = c_hi[k], clo = c_lo[k], chi_in = c_hi_in[k], clo_in = c_lo_in[k];
            if (viscous) {
                const double be = beta[k];
                const double tan_b = be / (2 * r0), tan_c = be * r0 / 2;
                const double chord = len_sx ? be / sx[i] : 0.0;
                const int pos = be >= 0;
                b_up[k] = b[k] + (pos ? tan_b : chord);
                b_lo[k] = b[k] + (pos ? chord : tan_b);
                const double c_pos = pos ? tan_c : 0.0, c_neg = pos ? 0.0 : tan_c;
                chi = chi + c_pos;
                clo = clo + c_neg;
                chi_in = chi_in + c_pos;
                clo_in = clo_in + c_neg;
            }
            L[k] = tlo - clo;
            H[k] = thi - chi;
            L_in[k] = tlo - clo_in;
            H_in[k] = thi - chi_in;
        }
    }
    Py_END_ALLOW_THREADS
    for (int k = 0; k < 16; k++) PyBuffer_Release(&bf[k]);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"passes", passes, METH_VARARGS, "TOPP-RA's backward and forward passes (see the source)."},
    {"between", between, METH_VARARGS, "second_order._between's bounds (see the source)."},
    {"rows", rows, METH_VARARGS, "The passes from each gridpoint's rows (see the source)."},
    {"sides", sides, METH_VARARGS, "coefficients._coulomb_sides' selection (see the source)."},
    {"xmax", xmax, METH_VARARGS, "second_order._xmax (see the source)."},
    {"torque_rows", torque_rows, METH_VARARGS, "second_order's torque rows (see the source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_reach", NULL, -1, methods};

PyMODINIT_FUNC PyInit__reach(void) { return PyModule_Create(&module); }
