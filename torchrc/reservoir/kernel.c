#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifdef RC_MVEC /* glibc's vector exp (libmvec, <= 4 ulp): the sigmoid loop vectorises */
#pragma omp declare simd notinbranch
extern float expf(float);
#pragma omp declare simd notinbranch
extern double exp(double);
#endif

/* REAL is float or double (-DREAL=...). One network k reads: */
typedef struct {
    int64_t K, R, O, M;          /* networks, inputs, outputs, reservoir neurons; P = R + O + M */
    REAL *w;                     /* rows into the outputs: w[k * w_k + i * P + j], i < O */
    int64_t w_k;                 /* stride of k in w (N * P: Reservoir.weight is (K, N, P)) */
    const REAL *m_out;           /* (K, O, P) 0/1 mask of the output rows */
    const REAL *pm;              /* (K, P) 1 where unit j is wired to some output */
    const int32_t *row_ptr;      /* (K * M + 1) CSR of the fixed rows into the reservoir */
    const int32_t *col;          /* (nnz) presynaptic index in [0, P) */
    const REAL *val;             /* (nnz) */
    REAL *gain, *bias;           /* (K, M) */
    const REAL *centre, *scale;  /* (R) input encoding u_enc = (u - centre) / scale */
} rc_net;

/* eq. (2)-(4) for one network k and one presynaptic vector z (P): out (O), xr, yr (M) */
static void forward1(const rc_net *n, int64_t k, const REAL *restrict z, REAL *restrict out,
                     REAL *restrict xr, REAL *restrict yr) {
    const int64_t O = n->O, M = n->M, P = n->R + n->O + n->M;
    const REAL *restrict w = n->w + k * n->w_k;
    for (int64_t i = 0; i < O; i++) {
        const REAL *restrict wi = w + i * P;
        REAL acc = 0;
#pragma omp simd reduction(+:acc)
        for (int64_t j = 0; j < P; j++) acc += wi[j] * z[j];
        out[i] = acc;
    }
    const int32_t *restrict rp = n->row_ptr + k * M;
    const int32_t *restrict col = n->col;
    const REAL *restrict val = n->val;
    for (int64_t i = 0; i < M; i++) { /* 4 partial sums: the adds overlap (throughput bound) */
        REAL a0 = 0, a1 = 0, a2 = 0, a3 = 0;
        int32_t p = rp[i];
        const int32_t e = rp[i + 1];
        for (; p + 3 < e; p += 4) {
            a0 += val[p] * z[col[p]];
            a1 += val[p + 1] * z[col[p + 1]];
            a2 += val[p + 2] * z[col[p + 2]];
            a3 += val[p + 3] * z[col[p + 3]];
        }
        for (; p < e; p++) a0 += val[p] * z[col[p]];
        xr[i] = (a0 + a1) + (a2 + a3);
    }
    const REAL *restrict a = n->gain + k * M, *restrict b = n->bias + k * M;
#pragma omp simd
    for (int64_t i = 0; i < M; i++) yr[i] = (REAL)1 / ((REAL)1 + EXP(-(b[i] + a[i] * xr[i])));
}

/* A tile of VL states: one 64-byte vector per neuron (GCC/Clang vector extension). */
typedef REAL vec __attribute__((vector_size(64)));
#define VL ((int64_t)(64 / sizeof(REAL)))

/* B states of network k in tiles of VL, the state index innermost: each weight is loaded once
   per tile and applied to VL states at once (sparse x dense product). zt (P), ot (O), xt (M):
   scratch tiles. Same sums in the same order as forward1, so the same results. */
static void forward_tiles(const rc_net *n, int64_t k, int64_t B, const REAL *u, int encode,
                          const REAL *x_out, int64_t ld_x, const REAL *y_res, int64_t ld_y,
                          REAL *out, REAL *buf, vec *zt, vec *ot, vec *xt) {
    const int64_t R = n->R, O = n->O, M = n->M, P = R + O + M, L = P + 2 * M;
    const REAL *restrict w = n->w + k * n->w_k;
    const int32_t *restrict rp = n->row_ptr + k * M;
    const REAL *restrict a = n->gain + k * M, *restrict bb = n->bias + k * M;
    for (int64_t b0 = 0; b0 < B; b0 += VL) {
        const int64_t nb = B - b0 < VL ? B - b0 : VL;
        for (int64_t c = 0; c < VL; c++) { /* z of state b0 + c: its row of buf and lane c */
            const int64_t cc = c < nb ? c : 0, s = k * B + b0 + cc;
            REAL *zs = buf + s * L;
            const REAL *us = u + (b0 + cc) * R;
            for (int64_t r = 0; r < R; r++)
                zs[r] = encode ? (us[r] - n->centre[r]) / n->scale[r] : us[r];
            memcpy(zs + R, x_out + s * ld_x, O * sizeof(REAL));
            memcpy(zs + R + O, y_res + s * ld_y, M * sizeof(REAL));
            for (int64_t j = 0; j < P; j++) zt[j][c] = zs[j];
        }
        for (int64_t i = 0; i < O; i++) { /* dense output rows (zeros skipped) */
            vec acc = {0};
            const REAL *restrict wi = w + i * P;
            for (int64_t j = 0; j < P; j++)
                if (wi[j] != 0) acc += wi[j] * zt[j];
            ot[i] = acc;
        }
        for (int64_t i = 0; i < M; i++) { /* CSR reservoir rows, 4 partial sums as forward1 */
            vec a0 = {0}, a1 = {0}, a2 = {0}, a3 = {0};
            int32_t p = rp[i];
            const int32_t e = rp[i + 1];
            for (; p + 3 < e; p += 4) {
                a0 += n->val[p] * zt[n->col[p]];
                a1 += n->val[p + 1] * zt[n->col[p + 1]];
                a2 += n->val[p + 2] * zt[n->col[p + 2]];
                a3 += n->val[p + 3] * zt[n->col[p + 3]];
            }
            for (; p < e; p++) a0 += n->val[p] * zt[n->col[p]];
            xt[i] = (a0 + a1) + (a2 + a3);
        }
        for (int64_t c = 0; c < nb; c++) { /* back to rows; eq. (4) per row */
            const int64_t s = k * B + b0 + c;
            REAL *restrict xs = buf + s * L + P, *restrict ys = xs + M;
            for (int64_t i = 0; i < O; i++) out[s * O + i] = ot[i][c];
            for (int64_t i = 0; i < M; i++) xs[i] = xt[i][c];
#pragma omp simd
            for (int64_t i = 0; i < M; i++) ys[i] = (REAL)1 / ((REAL)1 + EXP(-(bb[i] + a[i] * xs[i])));
        }
    }
}

/* One step for networks k0..k1-1 and B states each. u[k * u_k + b * R + r] (u_k = 0: shared);
   encode != 0 applies the input encoding; check != 0 returns 2 (before writing anything) if an
   input is NaN or inf. State in: row s = k * B + b of x_out (O) at x_out + s * ld_x, of y_res
   (M) at y_res + s * ld_y. Out: out (K, B, O); row s of buf (K, B, P + 2M) is
   [z (P) | xr (M) | yr (M)]. */
int rc_step(const rc_net *n, int64_t B, const REAL *u, int64_t u_k, int encode, int check,
            const REAL *x_out, int64_t ld_x, const REAL *y_res, int64_t ld_y, REAL *out,
            REAL *buf, int64_t k0, int64_t k1) {
    const int64_t R = n->R, O = n->O, M = n->M, P = R + O + M, L = P + 2 * M;
    if (check) {
        const int64_t n_u = (u_k ? k1 : 1) * (u_k ? u_k : B * R);
        for (int64_t i = 0; i < n_u; i++)
            if (!isfinite(u[i])) return 2;
    }
    if (B >= VL) {
        vec *tmp = (vec *)aligned_alloc(64, (P + O + M) * sizeof(vec));
        if (!tmp) return 1;
        for (int64_t k = k0; k < k1; k++)
            forward_tiles(n, k, B, u + k * u_k, encode, x_out, ld_x, y_res, ld_y, out, buf, tmp,
                          tmp + P, tmp + P + O);
        free(tmp);
        return 0;
    }
    for (int64_t k = k0; k < k1; k++)
        for (int64_t b = 0; b < B; b++) {
            const int64_t s = k * B + b;
            REAL *zs = buf + s * L;
            const REAL *us = u + k * u_k + b * R;
            if (encode)
                for (int64_t r = 0; r < R; r++) zs[r] = (us[r] - n->centre[r]) / n->scale[r];
            else
                memcpy(zs, us, R * sizeof(REAL));
            memcpy(zs + R, x_out + s * ld_x, O * sizeof(REAL));
            memcpy(zs + R + O, y_res + s * ld_y, M * sizeof(REAL));
            forward1(n, k, zs, out + s * O, zs + P, zs + P + M);
        }
    return 0;
}

static REAL clip(REAL v, REAL lo, REAL hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* T training steps (batch 1) for networks k0..k1-1; see torchrc/reservoir/native.py for the equations.
   u (T, R) encoded inputs and d (T, O) targets, shared by all networks.
   State in/out: x_out (K, O), x_res, y_res (K, M), e_prev (K, O), has_prev (K).
   lr_b, lr_i (T): BPDC / IP learning rate of each step (NULL: rule off).
   hyper (K, 6): per network [BPDC lr scale, IP lr scale, eps, h = mu + 1/2, c = 1 - h^2/mu, 1/mu].
   d == NULL: no targets (no errors, no BPDC; e_prev and has_prev untouched), e.g. inference.
   Out: sq (K) sum of squared output errors, z_last (K, P) presynaptic vector of the last step,
   outs (T, K, O) every step's outputs if not NULL. */
int rc_cycle(const rc_net *n, int64_t T, const REAL *u, const REAL *d, REAL *x_out, REAL *x_res,
             REAL *y_res, REAL *e_prev, int32_t *has_prev, const double *lr_b, const double *lr_i,
             const double *hyper, double a_min, double a_max, double b_max, int feedback,
             double *sq, REAL *z_last, REAL *outs, int64_t k0, int64_t k1) {
    const int64_t R = n->R, O = n->O, M = n->M, P = R + O + M;
    REAL *buf = (REAL *)malloc((P + 3 * O + M) * sizeof(REAL));
    if (!buf) return 1;
    REAL *z = buf, *out = z + P, *e = out + O, *cf = e + O, *xr = cf + O;
    for (int64_t k = k0; k < k1; k++) {
        REAL *w = n->w + k * n->w_k;
        const REAL *m = n->m_out + k * O * P, *pm = n->pm + k * P;
        REAL *a = n->gain + k * M, *b = n->bias + k * M;
        REAL *xo = x_out + k * O, *yk = y_res + k * M, *ep = e_prev + k * O;
        const double *hk = hyper + k * 6;
        const REAL eps = (REAL)hk[2], h = (REAL)hk[3], c = (REAL)hk[4], inv_mu = (REAL)hk[5];
        const REAL amin = (REAL)a_min, amax = (REAL)a_max, bmax = (REAL)b_max;
        double s = 0;
        memcpy(z + R, xo, O * sizeof(REAL));
        memcpy(z + R + O, yk, M * sizeof(REAL));
        for (int64_t t = 0; t < T; t++) {
            memcpy(z, u + t * R, R * sizeof(REAL));
            /* eq. (2)-(4); z keeps y(k) for BPDC, yk receives y(k+1) */
            forward1(n, k, z, out, xr, yk);
            if (outs) memcpy(outs + (t * n->K + k) * O, out, O * sizeof(REAL));
            if (d)
                for (int64_t i = 0; i < O; i++) {
                    e[i] = out[i] - d[t * O + i];
                    s += (double)e[i] * (double)e[i];
                }
            if (lr_b && d) { /* BPDC on the output rows, with the weights before the update */
                REAL norm = 0;
#pragma omp simd reduction(+:norm)
                for (int64_t j = 0; j < P; j++) norm += z[j] * z[j] * pm[j];
                norm += eps;
                const REAL alpha = (REAL)(-(lr_b[t] * hk[0]));
                for (int64_t i = 0; i < O; i++) {
                    REAL g = e[i];
                    if (feedback && has_prev[k]) {
                        const REAL *woo = w + i * P + R;
                        for (int64_t s2 = 0; s2 < O; s2++) g -= woo[s2] * ep[s2];
                    }
                    cf[i] = alpha * (g / norm);
                }
                for (int64_t i = 0; i < O; i++) {
                    REAL *restrict wi = w + i * P;
                    const REAL *restrict mi = m + i * P;
                    const REAL ci = cf[i];
#pragma omp simd
                    for (int64_t j = 0; j < P; j++) wi[j] = (wi[j] + ci * z[j]) * mi[j];
                }
            }
            if (lr_i) { /* IP on gain and bias, with x = xr, y = the new activity */
                const REAL eta = (REAL)(lr_i[t] * hk[1]);
                for (int64_t i = 0; i < M; i++) {
                    const REAL tt = yk[i] - h, q = c + inv_mu * tt * tt;
                    const REAL qa = (REAL)1 / a[i] + xr[i] * q;
                    a[i] = clip(a[i] + eta * qa, amin, amax);
                    b[i] = clip(b[i] + eta * q, -bmax, bmax);
                }
            }
            if (t == T - 1 && z_last) memcpy(z_last + k * P, z, P * sizeof(REAL));
            /* state k+1 */
            memcpy(xo, out, O * sizeof(REAL));
            memcpy(z + R, out, O * sizeof(REAL));
            if (d) {
                memcpy(ep, e, O * sizeof(REAL));
                has_prev[k] = 1;
            }
            memcpy(z + R + O, yk, M * sizeof(REAL));
        }
        memcpy(x_res + k * M, xr, M * sizeof(REAL));
        sq[k] = s;
    }
    free(buf);
    return 0;
}
