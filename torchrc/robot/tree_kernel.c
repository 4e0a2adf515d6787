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
