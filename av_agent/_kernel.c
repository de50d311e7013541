/* The training step of both models, compiled: forward, backward and Adam in one C loop.
 *
 * Why: at 60-120 rows x 32 units a step of both models is ~1.5 MFLOP, and torch spends most
 * of its ~110 us in op dispatch and in MKL's set-up of tiny matrices (av_agent/fast.py). Here
 * the whole ``iterations``-step call runs without Python or dispatch (~30 us a step), a row's
 * hidden layer held as H/8 AVX2 registers, the w2 and w1 gradients updated once per row pair.
 *
 * Same result on every machine: every multiply-add is an explicit _mm256_fmadd_ps or a plain
 * C expression compiled with -ffp-contract=off (no implicit FMA), nothing is reassociated
 * (no -ffast-math), and every sum runs in a fixed order that depends only on the data: no
 * BLAS, no dispatch on the CPU's features. The result depends on nothing but the inputs.
 *
 * The parameter layout is av_agent/network.py's flat buffer (both models stacked):
 *   w1 (2, 10, H) rows 0-8 input weights, row 9 the bias; w2 (2, H, H); b2 (2, 1, H);
 *   w3 (2, H, 3); b3 (2, 1, 3).
 * Model 0 (unaware) reads the first 8 inputs; its music weight gets no gradient.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <immintrin.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define OBS 9            /* observation values; the 10th input row of w1 is the bias */
#define IN_ROWS (OBS + 1)
#define N_ACT 3
#define MAX_NV 16        /* hidden width up to 128 (H = 8 * nv) */
#define FLUSH_EVERY 128  /* as av_agent/fast.py: tiny Adam moments are zeroed this often */
#define FLUSH_BELOW 1e-30f

typedef struct {
    float *w1, *w2, *b2, *w3, *b3;
} Layers;

static Layers layers(float *flat, int h, int k) {
    Layers l;
    float *w1 = flat, *w2 = w1 + 2 * IN_ROWS * h, *b2 = w2 + 2 * h * h;
    float *w3 = b2 + 2 * h, *b3 = w3 + 2 * h * N_ACT;
    l.w1 = w1 + k * IN_ROWS * h;
    l.w2 = w2 + k * h * h;
    l.b2 = b2 + k * h;
    l.w3 = w3 + k * h * N_ACT;
    l.b3 = b3 + k * N_ACT;
    return l;
}

static Py_ssize_t n_params(int h) { return 2 * ((Py_ssize_t)IN_ROWS * h + h * h + h + h * N_ACT + N_ACT); }

/* Sum of the 8 lanes in one fixed order. */
static inline float hsum(__m256 v) {
    float t[8];
    _mm256_storeu_ps(t, v);
    return ((t[0] + t[1]) + (t[2] + t[3])) + ((t[4] + t[5]) + (t[6] + t[7]));
}

/* Hidden layers of model k for one normalised observation x: h1, h2 (relu'd) stored. */
static inline __attribute__((always_inline)) void hidden_layers(
        const Layers *l, const float *x, int n_in, int nv, float *h1, float *h2) {
    const int h = 8 * nv;
    __m256 acc[MAX_NV];
    const __m256 zero = _mm256_setzero_ps();
    for (int v = 0; v < nv; v++) acc[v] = _mm256_loadu_ps(l->w1 + OBS * h + 8 * v);
    for (int i = 0; i < n_in; i++) {
        if (x[i] == 0.0f) continue;  /* adds exactly 0 */
        const __m256 xi = _mm256_set1_ps(x[i]);
        for (int v = 0; v < nv; v++)
            acc[v] = _mm256_fmadd_ps(xi, _mm256_loadu_ps(l->w1 + i * h + 8 * v), acc[v]);
    }
    __m256 odd[MAX_NV];  /* two chains of FMAs (even and odd rows of w2): half the latency */
    for (int v = 0; v < nv; v++) {
        _mm256_storeu_ps(h1 + 8 * v, _mm256_max_ps(acc[v], zero));
        acc[v] = _mm256_loadu_ps(l->b2 + 8 * v);
        odd[v] = zero;
    }
    for (int i = 0; i < h; i += 2) {
        const __m256 a = _mm256_set1_ps(h1[i]), b = _mm256_set1_ps(h1[i + 1]);
        for (int v = 0; v < nv; v++) {
            acc[v] = _mm256_fmadd_ps(a, _mm256_loadu_ps(l->w2 + i * h + 8 * v), acc[v]);
            odd[v] = _mm256_fmadd_ps(b, _mm256_loadu_ps(l->w2 + (i + 1) * h + 8 * v), odd[v]);
        }
    }
    for (int v = 0; v < nv; v++)
        _mm256_storeu_ps(h2 + 8 * v, _mm256_max_ps(_mm256_add_ps(acc[v], odd[v]), zero));
}

/* Q of one action: b3 + h2 . w3t[a], the products summed lane-wise then across lanes. */
static inline __attribute__((always_inline)) float q_of(
        const Layers *l, const float *w3t, const float *h2, int a, int nv) {
    __m256 s = _mm256_mul_ps(_mm256_loadu_ps(h2), _mm256_loadu_ps(w3t + a * 8 * nv));
    for (int v = 1; v < nv; v++)
        s = _mm256_fmadd_ps(_mm256_loadu_ps(h2 + 8 * v), _mm256_loadu_ps(w3t + a * 8 * nv + 8 * v), s);
    return l->b3[a] + hsum(s);
}

static void transpose_w3(const Layers *l, int h, float *w3t) {
    for (int i = 0; i < h; i++)
        for (int a = 0; a < N_ACT; a++) w3t[a * h + i] = l->w3[i * N_ACT + a];
}

/* Q-values (n, 3) of model k for normalised observations x (n, 9). */
static void forward_rows(float *flat, int h, int k, const float *x, Py_ssize_t n, float *q,
                         float *scratch) {
    const int nv = h / 8, n_in = k == 0 ? OBS - 1 : OBS;
    Layers l = layers(flat, h, k);
    float *h1 = scratch, *h2 = h1 + h, *w3t = h2 + h;
    transpose_w3(&l, h, w3t);
    for (Py_ssize_t r = 0; r < n; r++) {
        hidden_layers(&l, x + r * OBS, n_in, nv, h1, h2);
        for (int a = 0; a < N_ACT; a++) q[r * N_ACT + a] = q_of(&l, w3t, h2, a, nv);
    }
}

/* One row's forward pass and the gradient parts that stay per row (b3, w3, b2, w1's bias
 * row); leaves h1, dh2 and dh1 for the row-pair updates of w2 and w1. */
static inline __attribute__((always_inline)) float row_pass(
        const Layers *l, const Layers *g, const float *w3t, float *gw3t, const float *w2t,
        const float *xr, int a, float yr, float scale, int n_in, int nv, float *h1, float *h2,
        float *dh2, float *dh1) {
    const int h = 8 * nv;
    const __m256 zero = _mm256_setzero_ps();
    hidden_layers(l, xr, n_in, nv, h1, h2);
    const float err = q_of(l, w3t, h2, a, nv) - yr;
    const float d = scale * err;
    const __m256 vd = _mm256_set1_ps(d);
    g->b3[a] += d;
    for (int v = 0; v < nv; v++) {
        const __m256 h2v = _mm256_loadu_ps(h2 + 8 * v);
        float *gw = gw3t + a * h + 8 * v;
        _mm256_storeu_ps(gw, _mm256_fmadd_ps(vd, h2v, _mm256_loadu_ps(gw)));
        const __m256 mask = _mm256_cmp_ps(h2v, zero, _CMP_GT_OQ);
        const __m256 dh = _mm256_and_ps(_mm256_mul_ps(vd, _mm256_loadu_ps(w3t + a * h + 8 * v)),
                                        mask);
        _mm256_storeu_ps(dh2 + 8 * v, dh);
        _mm256_storeu_ps(g->b2 + 8 * v, _mm256_add_ps(_mm256_loadu_ps(g->b2 + 8 * v), dh));
    }
    __m256 acc[MAX_NV], odd[MAX_NV];  /* dh1 = (dh2 W2^T) masked by h1 > 0; two chains */
    for (int v = 0; v < nv; v++) acc[v] = odd[v] = zero;
    for (int j = 0; j < h; j += 2) {
        const __m256 p = _mm256_set1_ps(dh2[j]), q = _mm256_set1_ps(dh2[j + 1]);
        for (int v = 0; v < nv; v++) {
            acc[v] = _mm256_fmadd_ps(p, _mm256_loadu_ps(w2t + j * h + 8 * v), acc[v]);
            odd[v] = _mm256_fmadd_ps(q, _mm256_loadu_ps(w2t + (j + 1) * h + 8 * v), odd[v]);
        }
    }
    for (int v = 0; v < nv; v++) {
        const __m256 mask = _mm256_cmp_ps(_mm256_loadu_ps(h1 + 8 * v), zero, _CMP_GT_OQ);
        const __m256 dh = _mm256_and_ps(_mm256_add_ps(acc[v], odd[v]), mask);
        _mm256_storeu_ps(dh1 + 8 * v, dh);
        float *bias = g->w1 + OBS * h + 8 * v;
        _mm256_storeu_ps(bias, _mm256_add_ps(_mm256_loadu_ps(bias), dh));
    }
    return err * err;
}

/* rows[i] += a0[i] * d0 (+ a1[i] * d1): an outer-product update for one row or a pair, each
 * element taking row r's term before row r + 1's, as one row at a time would. */
static inline __attribute__((always_inline)) void outer_update(
        float *rows, int n_rows, const float *a0, const float *d0, const float *a1,
        const float *d1, int pair, int nv, int skip_zero) {
    const int h = 8 * nv;
    for (int i = 0; i < n_rows; i++) {
        const int use0 = !skip_zero || a0[i] != 0.0f, use1 = pair && (!skip_zero || a1[i] != 0.0f);
        if (!use0 && !use1) continue;
        const __m256 s0 = _mm256_set1_ps(a0[i]), s1 = _mm256_set1_ps(pair ? a1[i] : 0.0f);
        float *row = rows + i * h;
        for (int v = 0; v < nv; v++) {
            __m256 t = _mm256_loadu_ps(row + 8 * v);
            if (use0) t = _mm256_fmadd_ps(s0, _mm256_loadu_ps(d0 + 8 * v), t);
            if (use1) t = _mm256_fmadd_ps(s1, _mm256_loadu_ps(d1 + 8 * v), t);
            _mm256_storeu_ps(row + 8 * v, t);
        }
    }
}

/* Gradient of model k's mean squared error at the taken actions, into grad (same layout as
 * flat, zeroed by the caller); returns the sum of squared errors. Rows go in pairs so that
 * the w2 and w1 gradients are loaded and stored once per pair. */
static inline __attribute__((always_inline)) float model_gradient(
        float *flat, float *grad, int k, const float *x, const int64_t *actions,
        const float *y, Py_ssize_t n, int nv, float *scratch) {
    const int h = 8 * nv, n_in = k == 0 ? OBS - 1 : OBS;
    Layers l = layers(flat, h, k), g = layers(grad, h, k);
    float *h1 = scratch, *h2 = h1 + 2 * h, *w3t = h2 + h, *gw3t = w3t + N_ACT * h;
    float *w2t = gw3t + N_ACT * h, *dh2 = w2t + h * h, *dh1 = dh2 + 2 * h;
    const float scale = 2.0f / (float)n;  /* d(mean of squares)/dq */
    float sse = 0.0f;
    transpose_w3(&l, h, w3t);
    for (int i = 0; i < h; i++)
        for (int j = 0; j < h; j++) w2t[j * h + i] = l.w2[i * h + j];
    memset(gw3t, 0, sizeof(float) * N_ACT * h);
    for (Py_ssize_t r = 0; r < n; r += 2) {
        const int pair = r + 1 < n;
        for (int s = 0; s <= pair; s++)
            sse += row_pass(&l, &g, w3t, gw3t, w2t, x + (r + s) * OBS, (int)actions[r + s],
                            y[r + s], scale, n_in, nv, h1 + s * h, h2, dh2 + s * h,
                            dh1 + s * h);
        outer_update(g.w2, h, h1, dh2, h1 + h, dh2 + h, pair, nv, 0);
        outer_update(g.w1, n_in, x + r * OBS, dh1, x + (r + 1) * OBS, dh1 + h, pair, nv, 1);
    }
    for (int i = 0; i < h; i++)
        for (int a = 0; a < N_ACT; a++) g.w3[i * N_ACT + a] = gw3t[a * h + i];
    return sse;
}

static float gradient(float *flat, float *grad, int k, const float *x, const int64_t *actions,
                      const float *y, Py_ssize_t n, int nv, float *scratch) {
    if (nv == 4)  /* the paper's 32 units: a copy with the width fixed, held in registers */
        return model_gradient(flat, grad, k, x, actions, y, n, 4, scratch);
    return model_gradient(flat, grad, k, x, actions, y, n, nv, scratch);
}

/* torch.optim.Adam's update (defaults: betas 0.9, 0.999, eps 1e-8, no weight decay). */
static void adam(float *p, const float *g, float *m1, float *m2, Py_ssize_t len, long step,
                 double lr) {
    const double bias1 = 1.0 - pow(0.9, (double)step), bias2 = 1.0 - pow(0.999, (double)step);
    const float step_size = (float)(lr / bias1), bias2_sqrt = (float)sqrt(bias2);
    const float one_minus_b1 = (float)(1.0 - 0.9), b2 = 0.999f, one_minus_b2 = (float)(1.0 - 0.999);
    for (Py_ssize_t i = 0; i < len; i++) {
        m1[i] = m1[i] + one_minus_b1 * (g[i] - m1[i]);
        m2[i] = b2 * m2[i] + one_minus_b2 * g[i] * g[i];
        const float denom = sqrtf(m2[i]) / bias2_sqrt + 1e-8f;
        p[i] = p[i] - step_size * m1[i] / denom;
    }
    if (step % FLUSH_EVERY == 0)
        for (Py_ssize_t i = 0; i < len; i++) {
            if (fabsf(m1[i]) < FLUSH_BELOW) m1[i] = 0.0f;
            if (fabsf(m2[i]) < FLUSH_BELOW) m2[i] = 0.0f;
        }
}

/* y[k][r] = reward[r] + gamma * max_a Q_target_k(next_x[r]) * (not done[r]) */
static void bootstrap_targets(float *target, int h, const float *next_x, const float *rewards,
                              const uint8_t *dones, Py_ssize_t n, float gamma, float *y,
                              float *q, float *scratch) {
    for (int k = 0; k < 2; k++) {
        forward_rows(target, h, k, next_x, n, q, scratch);
        for (Py_ssize_t r = 0; r < n; r++) {
            const float *qr = q + r * N_ACT;
            float best = qr[0];
            for (int a = 1; a < N_ACT; a++) best = qr[a] > best ? qr[a] : best;
            const float live = dones[r] ? 0.0f : 1.0f;
            y[k * n + r] = rewards[r] + gamma * (best * live);
        }
    }
}

static int check(Py_buffer *b, Py_ssize_t items, Py_ssize_t itemsize, const char *name) {
    if (b->len != items * itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, expected %zd", name, b->len,
                     items * itemsize);
        return 0;
    }
    return 1;
}

static int check_hidden(int h) {
    if (h < 8 || h % 8 != 0 || h / 8 > MAX_NV) {
        PyErr_Format(PyExc_ValueError, "hidden must be a multiple of 8 in 8..%d (got %d)",
                     8 * MAX_NV, h);
        return 0;
    }
    return 1;
}

/* fit(flat, exp_avg, exp_avg_sq, target, x, next_x, actions, rewards, dones, hidden,
 *     iterations, steps, target_sync, mode, gamma, lr) -> (loss unaware, loss aware)
 * mode 0: y = rewards for both models (Monte-Carlo); 1: bootstrapped from the target net,
 * copied from flat whenever steps % target_sync == 0, targets recomputed then and at i = 0.
 * steps: gradient steps taken before this call. All float32 buffers are C-contiguous. */
static PyObject *fit(PyObject *self, PyObject *args) {
    Py_buffer flat, m1, m2, target, x, next_x, actions, rewards, dones;
    int h, iterations, target_sync, mode;
    long steps;
    double gamma, lr;
    if (!PyArg_ParseTuple(args, "w*w*w*w*y*y*y*y*y*iiliidd", &flat, &m1, &m2, &target, &x,
                          &next_x, &actions, &rewards, &dones, &h, &iterations, &steps,
                          &target_sync, &mode, &gamma, &lr))
        return NULL;
    PyObject *result = NULL;
    float *grad = NULL, *y = NULL, *q = NULL, *scratch = NULL;
    const Py_ssize_t n = x.len / (Py_ssize_t)(OBS * sizeof(float));
    float loss[2] = {NAN, NAN};
    if (!check_hidden(h)) goto done;
    const Py_ssize_t len = n_params(h);
    if (n < 1 || !check(&flat, len, 4, "flat") || !check(&m1, len, 4, "exp_avg") ||
        !check(&m2, len, 4, "exp_avg_sq") || !check(&target, len, 4, "target") ||
        !check(&x, n * OBS, 4, "x") || !check(&next_x, n * OBS, 4, "next_x") ||
        !check(&actions, n, 8, "actions") || !check(&rewards, n, 4, "rewards") ||
        !check(&dones, n, 1, "dones"))
        goto done;
    if (target_sync < 1 || iterations < 0 || steps < 0) {
        PyErr_SetString(PyExc_ValueError, "iterations, steps >= 0 and target_sync >= 1");
        goto done;
    }
    const int64_t *act = actions.buf;
    for (Py_ssize_t r = 0; r < n; r++)
        if (act[r] < 0 || act[r] >= N_ACT) {
            PyErr_Format(PyExc_ValueError, "action %lld at row %zd", (long long)act[r], r);
            goto done;
        }
    grad = malloc(sizeof(float) * len);
    y = malloc(sizeof(float) * 2 * n);
    q = malloc(sizeof(float) * N_ACT * n);
    scratch = malloc(sizeof(float) * (3 * h + 2 * N_ACT * h + h * h + 4 * h));
    if (!grad || !y || !q || !scratch) {
        PyErr_NoMemory();
        goto done;
    }
    float *p = flat.buf, *tp = target.buf;
    if (mode == 0) {
        memcpy(y, rewards.buf, sizeof(float) * n);
        memcpy(y + n, rewards.buf, sizeof(float) * n);
    }
    Py_BEGIN_ALLOW_THREADS
    for (int i = 0; i < iterations; i++) {
        if (mode != 0) {
            const int sync = steps % target_sync == 0;
            if (sync) memcpy(tp, p, sizeof(float) * len);
            if (sync || i == 0)
                bootstrap_targets(tp, h, next_x.buf, rewards.buf, dones.buf, n, (float)gamma,
                                  y, q, scratch);
        }
        memset(grad, 0, sizeof(float) * len);
        for (int k = 0; k < 2; k++)
            loss[k] = gradient(p, grad, k, x.buf, act, y + k * n, n, h / 8, scratch) / (float)n;
        steps += 1;
        adam(p, grad, m1.buf, m2.buf, len, steps, lr);
    }
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("(dd)", (double)loss[0], (double)loss[1]);
done:
    free(grad);
    free(y);
    free(q);
    free(scratch);
    PyBuffer_Release(&flat); PyBuffer_Release(&m1); PyBuffer_Release(&m2);
    PyBuffer_Release(&target); PyBuffer_Release(&x); PyBuffer_Release(&next_x);
    PyBuffer_Release(&actions); PyBuffer_Release(&rewards); PyBuffer_Release(&dones);
    return result;
}

/* forward(flat, x, hidden, model, out): Q-values (n, 3) of model 0|1 for x (n, 9). */
static PyObject *forward(PyObject *self, PyObject *args) {
    Py_buffer flat, x, out;
    int h, k;
    if (!PyArg_ParseTuple(args, "y*y*iiw*", &flat, &x, &h, &k, &out)) return NULL;
    PyObject *result = NULL;
    float *scratch = NULL;
    const Py_ssize_t n = x.len / (Py_ssize_t)(OBS * sizeof(float));
    if (!check_hidden(h)) goto done;
    if (!check(&flat, n_params(h), 4, "flat") || !check(&x, n * OBS, 4, "x") ||
        !check(&out, n * N_ACT, 4, "out"))
        goto done;
    if (k != 0 && k != 1) {
        PyErr_Format(PyExc_ValueError, "model must be 0 or 1 (got %d)", k);
        goto done;
    }
    scratch = malloc(sizeof(float) * (2 * h + N_ACT * h));
    if (!scratch) {
        PyErr_NoMemory();
        goto done;
    }
    forward_rows(flat.buf, h, k, x.buf, n, out.buf, scratch);
    result = Py_NewRef(Py_None);
done:
    free(scratch);
    PyBuffer_Release(&flat); PyBuffer_Release(&x); PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"fit", fit, METH_VARARGS, "iterations training steps of both models (see _kernel.c)"},
    {"forward", forward, METH_VARARGS, "Q-values of one model for a batch of observations"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel",
                                    "The compiled training step of av_agent (see _kernel.c).",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&module); }
