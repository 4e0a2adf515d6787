/* Forward kinematics and tool-tip Jacobian of a kinematic tree (torchrc.robot.tree_native).
 *
 * The tree is the numpy route's (torchrc.robot.tree._NumpyTree): M nodes, the N moving frames
 * above the output frames (parents before children), then E fixed output frames (the two tool-tip
 * links, then extra frames), then the identity (node M - 1, the parent of the roots). Per node i
 * and sample b, with th = k_i q[b, src_i] + c_i:
 *
 *     L_i   = sin(th) B_i0 + (1 - cos th) B_i1 + th B_i2 + B_i3        local transform (4x4)
 *     W_i   = W_par(i) L_i                                            world transform
 *     e_h   = R_{N+h} d_h + p_{N+h}                                   tool tip h = 0, 1
 *     a_i   = R_i axis_i,   col_hi = rev_hi a_i x (e_h - p_i) + pris_hi a_i
 *     J[b, 3h + r, j] = sum_i col_hi[r] colmap[i, j]                  (6, n) per sample
 *
 * Arrays are row-major doubles; W is (M, B, 16) and is written (all frames of all samples).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    int64_t M, N, E, n;
    const int64_t *src;      /* (M,) joint of each node */
    const double *kc;        /* (M, 2) mimic multiplier and offset, or NULL */
    const double *basis;     /* (M, 4, 16) */
    const int64_t *par;      /* (M,) parent node (M - 1: the identity) */
    const double *axes;      /* (N, 3) */
    const double *rev;       /* (2, N) revolute node above tip h */
    const double *pris;      /* (2, N) prismatic node above tip h, or NULL */
    const double *colmap;    /* (N, n) node -> joint columns */
} Tree;

/* out: W (M, B, 16), then tips (B, 2, 3), then J (B, 6, n) when jacobian != 0 */
int tree_fk(const Tree *t, int64_t B, const double *q, const double *d, double *out,
            int64_t jacobian)
{
    const int64_t M = t->M, N = t->N, n = t->n;
    const int64_t *src = t->src, *par = t->par;
    const double *kc = t->kc, *basis = t->basis, *axes = t->axes, *rev = t->rev,
                 *pris = t->pris, *colmap = t->colmap;
    double *W = out, *tips = out + M * B * 16, *J = jacobian ? tips + B * 6 : 0;
    for (int64_t b = 0; b < B; ++b) {
        const double *qb = q + b * n;
        double *I = W + ((M - 1) * B + b) * 16;
        memset(I, 0, 16 * sizeof(double));
        I[0] = I[5] = I[10] = I[15] = 1.0;
        for (int64_t i = 0; i < M - 1; ++i) {
            double th = qb[src[i]];
            if (kc) th = kc[2 * i] * th + kc[2 * i + 1];
            const double c0 = sin(th), c1 = 1.0 - cos(th), c2 = th;
            const double *B0 = basis + i * 64;
            double L[16];
            for (int k = 0; k < 16; ++k)
                L[k] = c0 * B0[k] + c1 * B0[16 + k] + c2 * B0[32 + k] + B0[48 + k];
            const double *P = W + (par[i] * B + b) * 16;
            double *O = W + (i * B + b) * 16;
            for (int r = 0; r < 4; ++r)
                for (int c = 0; c < 4; ++c)
                    O[4 * r + c] = P[4 * r] * L[c] + P[4 * r + 1] * L[4 + c]
                                 + P[4 * r + 2] * L[8 + c] + P[4 * r + 3] * L[12 + c];
        }
        double e[2][3];
        for (int h = 0; h < 2; ++h) {
            const double *T = W + ((N + h) * B + b) * 16;
            const double *dh = d + (b * 2 + h) * 3;
            for (int r = 0; r < 3; ++r)
                e[h][r] = T[4 * r] * dh[0] + T[4 * r + 1] * dh[1] + T[4 * r + 2] * dh[2]
                        + T[4 * r + 3];
            memcpy(tips + (b * 2 + h) * 3, e[h], 3 * sizeof(double));
        }
        if (!J) continue;
        double *Jb = J + b * 6 * n;
        memset(Jb, 0, 6 * n * sizeof(double));
        for (int64_t i = 0; i < N; ++i) {
            const double *T = W + (i * B + b) * 16;
            const double *ax = axes + i * 3;
            double a[3], p[3] = {T[3], T[7], T[11]};
            for (int r = 0; r < 3; ++r)
                a[r] = T[4 * r] * ax[0] + T[4 * r + 1] * ax[1] + T[4 * r + 2] * ax[2];
            for (int h = 0; h < 2; ++h) {
                const double rv = rev[h * N + i], pr = pris ? pris[h * N + i] : 0.0;
                if (rv == 0.0 && pr == 0.0) continue;
                const double l0 = e[h][0] - p[0], l1 = e[h][1] - p[1], l2 = e[h][2] - p[2];
                const double col[3] = {rv * (a[1] * l2 - a[2] * l1) + pr * a[0],
                                       rv * (a[2] * l0 - a[0] * l2) + pr * a[1],
                                       rv * (a[0] * l1 - a[1] * l0) + pr * a[2]};
                const double *cm = colmap + i * n;
                for (int r = 0; r < 3; ++r) {
                    double *row = Jb + (3 * h + r) * n;
                    for (int64_t j = 0; j < n; ++j) row[j] += col[r] * cm[j];
                }
            }
        }
    }
    return 0;
}


/* ---------------------------------------------------------------- the controller step
 * The equations of torchrc.robot.control / fast_step, per sample (n joints):
 *
 *   err = x_d - F(q, d) (6);  lam = lam0^2 + c_e |err|^2
 *   z   = alpha m (q_def - q + kappa p(q)),  p = max(lo_m - q, 0) - max(q - hi_m, 0)
 *   dq  = W^-1 J^T [(J W^-1 J^T + lam I)^-1 err - (J W^-1 J^T + eps I)^-1 J z] + z
 *         second pass when a joint leaves [lo, hi]: it is locked onto its limit (its column
 *         dropped, its motion J*locked taken from err) and dq += locked
 *   dq <- dq / max(1, max_j |dq_j| / step_limit_j)        (limit_speed)
 *   q'  = clip(q + dq, lo, hi);  pan = atan2(v_y, v_x), v = R^T (midpoint - (p + R offset)),
 *         rate-limited (limit_speed) and clipped
 */
typedef struct {
    int64_t n;
    int64_t gaze;            /* gaze (head-pan) joint, or -1 */
    int64_t gaze_node;       /* W node of the gaze joint's parent frame */
    double lam0_sq, c_e, eps, gain, gaze_step;
    const double *mask, *winv, *q_def, *lo, *hi, *lo_m, *hi_m, *step_limit, *gaze_offset;
} Ctrl;

/* x = A^-1 b for a symmetric positive definite 6x6 A (Cholesky); 1 if A is not SPD */
static int spd_solve6(const double *A, const double *b, double *x)
{
    double L[36], y[6];
    for (int i = 0; i < 6; ++i)
        for (int j = 0; j <= i; ++j) {
            double s = A[6 * i + j];
            for (int k = 0; k < j; ++k) s -= L[6 * i + k] * L[6 * j + k];
            if (i == j) {
                if (!(s > 0.0)) return 1;
                L[6 * i + i] = sqrt(s);
            } else {
                L[6 * i + j] = s / L[6 * j + j];
            }
        }
    for (int i = 0; i < 6; ++i) {
        double s = b[i];
        for (int k = 0; k < i; ++k) s -= L[6 * i + k] * y[k];
        y[i] = s / L[6 * i + i];
    }
    for (int i = 5; i >= 0; --i) {
        double s = y[i];
        for (int k = i + 1; k < 6; ++k) s -= L[6 * k + i] * x[k];
        x[i] = s / L[6 * i + i];
    }
    return 0;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* work: the tree_fk output with the Jacobian ((M B 16) + B 6 + B 6 n doubles). Returns 0, or 1
 * if a system was not positive definite (the caller falls back to another route). */
int ctrl_step(const Tree *t, const Ctrl *c, int64_t B, const double *q, const double *x,
              const double *d, double alpha, int64_t limit_speed, double *work, double *q_out,
              double *err_out, double *dq_out)
{
    const int64_t n = c->n, M = t->M;
    tree_fk(t, B, q, d, work, 1);
    const double *W = work, *tips = work + M * B * 16, *Jall = tips + B * 6;
    double winv[n], z[n], dq[n], locked[n], JW[6 * n];
    for (int64_t b = 0; b < B; ++b) {
        const double *qb = q + b * n, *J = Jall + b * 6 * n, *e = tips + b * 6, *xb = x + b * 6;
        double err[6], err2 = 0.0;
        for (int r = 0; r < 6; ++r) {
            err[r] = xb[r] - e[r];
            err2 += err[r] * err[r];
        }
        const double lam = c->lam0_sq + c->c_e * err2;
        for (int64_t j = 0; j < n; ++j) {
            const double pen = fmax(c->lo_m[j] - qb[j], 0.0) - fmax(qb[j] - c->hi_m[j], 0.0);
            z[j] = (alpha * c->mask[j]) * ((c->q_def[j] - qb[j]) + c->gain * pen);
            winv[j] = c->winv[j];
        }
        int have_locked = 0;
        for (int pass = 0; pass < 2; ++pass) {
            double A0[36], A1[36], Jz[6], y0[6], y1[6];
            for (int r = 0; r < 6; ++r)
                for (int64_t j = 0; j < n; ++j) JW[r * n + j] = J[r * n + j] * winv[j];
            for (int r = 0; r < 6; ++r) {
                for (int s = 0; s < 6; ++s) {
                    double acc = 0.0;
                    for (int64_t j = 0; j < n; ++j) acc += JW[r * n + j] * J[s * n + j];
                    A0[6 * r + s] = acc + (r == s ? lam : 0.0);
                    A1[6 * r + s] = acc + (r == s ? c->eps : 0.0);
                }
                double acc = 0.0;
                for (int64_t j = 0; j < n; ++j) acc += J[r * n + j] * z[j];
                Jz[r] = acc;
            }
            if (spd_solve6(A0, err, y0) || spd_solve6(A1, Jz, y1)) return 1;
            for (int64_t j = 0; j < n; ++j) {
                double acc = 0.0;
                for (int r = 0; r < 6; ++r) acc += JW[r * n + j] * (y0[r] - y1[r]);
                dq[j] = acc + z[j];
            }
            if (have_locked) {
                for (int64_t j = 0; j < n; ++j) dq[j] += locked[j];
                break;
            }
            int any = 0;
            for (int64_t j = 0; j < n; ++j) {
                const double qn = qb[j] + dq[j];
                const int out = qn < c->lo[j] || qn > c->hi[j];
                locked[j] = out ? clampd(qn, c->lo[j], c->hi[j]) - qb[j] : 0.0;
                any |= out;
            }
            if (!any) break;
            for (int r = 0; r < 6; ++r) {
                double acc = 0.0;
                for (int64_t j = 0; j < n; ++j) acc += J[r * n + j] * locked[j];
                err[r] -= acc;
            }
            for (int64_t j = 0; j < n; ++j)
                if (qb[j] + dq[j] < c->lo[j] || qb[j] + dq[j] > c->hi[j]) {  /* locked: dropped */
                    winv[j] = 0.0;
                    z[j] = 0.0;
                }
            have_locked = 1;
        }
        if (limit_speed) {
            double ratio = 0.0;
            for (int64_t j = 0; j < n; ++j) ratio = fmax(ratio, fabs(dq[j]) / c->step_limit[j]);
            const double s = fmax(ratio, 1.0);
            for (int64_t j = 0; j < n; ++j) dq[j] = dq[j] / s;
        }
        double *qo = q_out + b * n;
        for (int64_t j = 0; j < n; ++j) qo[j] = fmin(fmax(qb[j] + dq[j], c->lo[j]), c->hi[j]);
        if (c->gaze >= 0) {
            const int64_t g = c->gaze;
            const double *T = W + (c->gaze_node * B + b) * 16, *o = c->gaze_offset;
            double w[3];
            for (int r = 0; r < 3; ++r) {
                const double head = T[4 * r + 3] + T[4 * r] * o[0] + T[4 * r + 1] * o[1]
                                  + T[4 * r + 2] * o[2];
                w[r] = 0.5 * (xb[r] + xb[3 + r]) - head;
            }
            const double v0 = T[0] * w[0] + T[4] * w[1] + T[8] * w[2];
            const double v1 = T[1] * w[0] + T[5] * w[1] + T[9] * w[2];
            double dpan = atan2(v1, v0) - qb[g];
            if (limit_speed) dpan = fmin(fmax(dpan, -c->gaze_step), c->gaze_step);
            qo[g] = fmin(fmax(qb[g] + dpan, c->lo[g]), c->hi[g]);
        }
        err_out[b] = sqrt(err2);
        for (int64_t j = 0; j < n; ++j) dq_out[b * n + j] = qo[j] - qb[j];
    }
    return 0;
}
