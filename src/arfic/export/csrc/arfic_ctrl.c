/*
 * arfic_ctrl.c: the safety shell and the control laws of arfic's built-in controllers in C99.
 *
 * A line-by-line port of arfic's compiled kernels; each function names the Python function it
 * ports (arfic.control.shell, .arc, .arfic, .impedance, .pi, .open_loop, arfic.fuzzy.kernel,
 * arfic.schedule), where the equations, their numbers and their derivation are documented.
 * arfic's tests hold this file to those kernels bit for bit (tests/export/test_c_equivalence.py),
 * so every expression keeps the Python one's order of operations; min/max are Python's
 * (ax_min/ax_max: the first argument unless the second is strictly smaller/greater).
 */
#include <math.h>
#include "arfic_ctrl.h"
#include "arfic_ctrl_layout.h"

/* No fused multiply-add (numba's kernels have none): clang contracts a*b + c by default where the
 * target has FMA, and honours the standard pragma; gcc contracts only in its GNU modes (-std=gnu99)
 * and ignores the pragma, so build with -ffp-contract=off there. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#if !defined(ARFIC_CTRL_KERNEL) || ARFIC_CTRL_KERNEL < ARFIC_CTRL_KERNEL_OPEN_LOOP \
    || ARFIC_CTRL_KERNEL > ARFIC_CTRL_KERNEL_ARFIC
#error "arfic_ctrl_config.h must define ARFIC_CTRL_KERNEL as one of the ARFIC_CTRL_KERNEL_* of arfic_ctrl.h"
#endif

#define AX_ARC (ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_ARC || ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_ARFIC)

/* Python's max(a, b) and min(a, b) as numba compiles them. */
static double ax_max(double a, double b) { return b > a ? b : a; }
static double ax_min(double a, double b) { return b < a ? b : a; }

/* ------------------------------------------------------------------ arfic.control.shell */

/* _check_channel: 1 if the sample is bad; *nonfinite when it is not finite. */
static int check_channel(double v, double t, double lo, double hi, double rate, double good, double t_good,
                         double seeded, double T, int *nonfinite)
{
    *nonfinite = 0;
    if (!isfinite(v)) {
        *nonfinite = 1;
        return 1;
    }
    if (v < lo || v > hi)
        return 1;
    if (seeded != 0.0 && fabs(v - good) > rate * ax_max(t - t_good, T) * (1.0 + 1e-9))
        return 1;
    return 0;
}

/* plausible: m_out is m with implausible samples replaced; returns the number replaced. */
static int plausible(const double *p, double *s, const double *m, double *m_out, int *nonfin, int *unrecoverable)
{
    const double t = m[MEAS_t], T = p[CTRL_P_dt], seeded = s[CTRL_S_good_seeded];
    const double lo[5] = {p[CTRL_P_lo_x_p], p[CTRL_P_lo_v], p[CTRL_P_lo_P1], p[CTRL_P_lo_P2], p[CTRL_P_lo_F_L]};
    const double hi[5] = {p[CTRL_P_hi_x_p], p[CTRL_P_hi_v], p[CTRL_P_hi_P1], p[CTRL_P_hi_P2], p[CTRL_P_hi_F_L]};
    const double rate[5] = {p[CTRL_P_rate_x_p], p[CTRL_P_rate_v], p[CTRL_P_rate_P1], p[CTRL_P_rate_P2],
                            p[CTRL_P_rate_F_L]};
    const int good_at[5] = {CTRL_S_good_x_p, CTRL_S_good_v, CTRL_S_good_P1, CTRL_S_good_P2, CTRL_S_good_F_L};
    const int tgood_at[5] = {CTRL_S_good_t_x_p, CTRL_S_good_t_v, CTRL_S_good_t_P1, CTRL_S_good_t_P2,
                             CTRL_S_good_t_F_L};
    const int val_at[5] = {MEAS_x_p, MEAS_v, MEAS_P1, MEAS_P2, MEAS_F_L};
    double out_g[5], out_t[5];
    int i, n_rep = 0;
    *nonfin = 0;
    m_out[MEAS_t] = t;
    for (i = 0; i < 5; i++) {
        int nf;
        const double good = s[good_at[i]], tg = s[tgood_at[i]], v = m[val_at[i]];
        if (check_channel(v, t, lo[i], hi[i], rate[i], good, tg, seeded, T, &nf)) {
            n_rep += 1;
            *nonfin = *nonfin || nf;
            m_out[val_at[i]] = good;
            out_g[i] = good;
            out_t[i] = tg;
        } else {
            m_out[val_at[i]] = v;
            out_g[i] = v;
            out_t[i] = t;
        }
    }
    *unrecoverable = n_rep > 0 && seeded == 0.0;
    for (i = 0; i < 5; i++) {
        s[good_at[i]] = out_g[i];
        s[tgood_at[i]] = out_t[i];
    }
    if (!*unrecoverable)
        s[CTRL_S_good_seeded] = 1.0;
    return n_rep;
}

/* ------------------------------------------------------------------ arfic.plant.physics */

#if AX_ARC || ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_PI
/* valve_drops: the pressure drops across the two metering edges (Eqs 3-4) [Pa]. */
static void valve_drops(int forward, double P1, double P2, double P_s, double P_t, double *d1, double *d2)
{
    if (forward) {
        *d1 = P_s - P1;
        *d2 = P2 - P_t;
    } else {
        *d1 = P1 - P_t;
        *d2 = P_s - P2;
    }
}
#endif

#if AX_ARC
/* friction: F_fc0 tanh(eta v) [N] of Eq 1 and its slope [N s/m]. */
static double friction(double F_fc0, double eta, double v, double *slope)
{
    const double th = tanh(eta * v);
    if (slope)
        *slope = F_fc0 * eta * (1.0 - th * th);
    return F_fc0 * th;
}

/* ssqrt with d_tr = 0: the signed square root. */
static double ssqrt0(double d) { return d >= 0.0 ? sqrt(d) : -sqrt(-d); }

/* ------------------------------------------------------------------ arfic.control.arc */

/* damped_decay: e^(-cT) and the integral of e^(-cs) over [0, T]. */
static double damped_decay(double c, double T, double *kv)
{
    const double x = c * T;
    const double E = exp(-x);
    *kv = x > 1e-5 ? (1.0 - E) / c : T * (1.0 - 0.5 * x);
    return E;
}

/* The results of alpha2_terms. */
typedef struct {
    double a2, d_x2, d_fl, d_xs, d_xs1, d_int, d_th1, d_th2, x2eq, z2;
} ax_alpha2;

/* alpha2_terms: alpha2 (Eq 18 with [D2]) and its partial derivatives. */
static ax_alpha2 alpha2_terms(const double *p, double x2, double F_L, double xs, double xs_d1, double integ,
                              double th1, double th2)
{
    const double A1 = p[ARC_P_A1], k1 = p[ARC_P_k1], b = p[ARC_P_b], G = p[ARC_P_G];
    const double k2s1 = p[ARC_P_k2s1], h2 = p[ARC_P_h2], eps2 = p[ARC_P_eps2];
    const double z1 = x2 - xs;
    const double z2 = z1 + k1 * integ;
    const double x2eq = xs_d1 - k1 * z1;
    double df_fc, a2s, da2s, a2a;
    const double f_fc = friction(p[ARC_P_F_fc0], p[ARC_P_eta], x2, &df_fc);
    ax_alpha2 r;
    a2a = (b * x2 + F_L - G + f_fc + (x2eq - th2) / th1) / A1;
    a2s = -k2s1 * z2;
    da2s = -k2s1;
    if (h2 != 0.0) {
        const double tz = tanh(z2 / eps2);
        a2s -= h2 * tz;
        da2s -= h2 / eps2 * (1.0 - tz * tz);
    }
    r.a2 = a2a + a2s;
    r.d_x2 = (b + df_fc - k1 / th1) / A1 + da2s;
    r.d_fl = 1.0 / A1;
    r.d_xs = k1 / (th1 * A1) - da2s;
    r.d_xs1 = 1.0 / (th1 * A1);
    r.d_int = da2s * k1;
    r.d_th1 = -(x2eq - th2) / (th1 * th1 * A1);
    r.d_th2 = -1.0 / (th1 * A1);
    r.x2eq = x2eq;
    r.z2 = z2;
    return r;
}

/* load_rate_update: the filtered backward difference of F_L ([D6]) [N/s]. */
static double load_rate_update(const double *p, double *s, double F_L)
{
    const double T = p[ARC_P_dt], a = p[ARC_P_FL_a];
    const double fd = s[ARC_S_FL_seeded] != 0.0 ? a * s[ARC_S_FL_dot] + (1.0 - a) * (F_L - s[ARC_S_FL_prev]) / T : 0.0;
    s[ARC_S_FL_seeded] = 1.0;
    s[ARC_S_FL_prev] = F_L;
    s[ARC_S_FL_dot] = fd;
    return fd;
}

/* observe: the law's measurement and load-force rate, and the measured force with its rate. */
static void observe(const double *p, double *s, const double *meas, double *law, double *law_fd, double *f_out,
                    double *fd_out)
{
    double T, lp, wt, A1, A2, kqx, ps, pt, ct, V01, V02, xmin, xmax;
    double p1, p2, f, fd, fdd, x_prev, u_prev, seeded, th3, xm, P1m, P2m, Fm, mx, mv, mF, mFd, fh_prev;
    double law_F, law_Fd;
    int i;
    if (p[ARC_P_robust] == 0.0) {
        const double r = load_rate_update(p, s, meas[MEAS_F_L]);
        for (i = 0; i < MEAS_LEN; i++)
            law[i] = meas[i];
        *law_fd = r;
        *f_out = meas[MEAS_F_L];
        *fd_out = r;
        return;
    }
    T = p[ARC_P_dt], lp = p[ARC_P_obs_P_gain], wt = p[ARC_P_obs_F_wT];
    A1 = p[ARC_P_A1], A2 = p[ARC_P_A2], kqx = p[ARC_P_k_qx], ps = p[ARC_P_P_s], pt = p[ARC_P_P_t];
    ct = p[ARC_P_C_t];
    V01 = p[ARC_P_V01], V02 = p[ARC_P_V02], xmin = p[ARC_P_x_min], xmax = p[ARC_P_x_max];
    p1 = s[ARC_S_obs_P1], p2 = s[ARC_S_obs_P2], f = s[ARC_S_obs_F], fd = s[ARC_S_obs_Fd], fdd = s[ARC_S_obs_Fdd];
    x_prev = s[ARC_S_obs_x_prev], u_prev = s[ARC_S_obs_u_prev], seeded = s[ARC_S_obs_seeded];
    th3 = s[ARC_S_theta3];
    xm = meas[MEAS_x_p], P1m = meas[MEAS_P1], P2m = meas[MEAS_P2], Fm = meas[MEAS_F_L];
    mx = s[ARC_S_obs_Mx], mv = s[ARC_S_obs_Mv], mF = s[ARC_S_obs_MF], mFd = s[ARC_S_obs_MFd];
    fh_prev = A1 * p1 - A2 * p2;
    if (seeded == 0.0) {
        p1 = P1m, p2 = P2m, f = Fm, fd = 0.0, fdd = 0.0, x_prev = xm;
        fh_prev = A1 * p1 - A2 * p2;
    }
    if (lp > 0.0) {
        const double x1 = ax_min(ax_max(xm, xmin), xmax);
        const double kq = kqx * u_prev;
        double d1, d2, q1, q2, dx, leak, V1, V2;
        valve_drops(u_prev >= 0.0, p1, p2, ps, pt, &d1, &d2);
        q1 = kq * ssqrt0(d1), q2 = kq * ssqrt0(d2);
        dx = xm - x_prev;
        leak = ct * (p1 - p2) * T;
        V1 = V01 + A1 * x1, V2 = V02 - A2 * x1;   /* chamber_volumes, Eq 2 */
        p1 += th3 / V1 * (q1 * T - A1 * dx - leak);
        p2 += th3 / V2 * (-q2 * T + A2 * dx + leak);
        p1 += lp * (P1m - p1);
        p2 += lp * (P2m - p2);
    } else {
        p1 = P1m, p2 = P2m;
    }
    if (wt > 0.0) {
        const double fp = f + T * fd + 0.5 * T * T * fdd;
        const double r = Fm - fp;
        f = fp + 3.0 * wt * r;
        fd = fd + T * fdd + 3.0 * wt * wt / T * r;
        fdd = fdd + wt * wt * wt / (T * T) * r;
    } else {
        f = Fm, fd = load_rate_update(p, s, Fm);
    }
    law_F = f, law_Fd = fd;
    if (p[ARC_P_obs_M_on] != 0.0) {
        const double b = p[ARC_P_b], G = p[ARC_P_G], th1 = s[ARC_S_theta1], th2 = s[ARC_S_theta2];
        const double fh = A1 * p1 - A2 * p2;
        if (seeded == 0.0) {
            mx = xm, mv = meas[MEAS_v], mFd = 0.0;
            mF = fh - b * mv - friction(p[ARC_P_F_fc0], p[ARC_P_eta], mv, 0) + G + th2 / th1;
        } else {
            double kv, a0, v_next, r;
            const double E = damped_decay(th1 * b, T, &kv);
            a0 = th1 * (0.5 * (fh_prev + fh) - friction(p[ARC_P_F_fc0], p[ARC_P_eta], mv, 0) + G
                        - mF - 0.5 * T * mFd) + th2;
            v_next = E * mv + kv * a0;
            mx = mx + 0.5 * T * (mv + v_next);
            mv = v_next;
            mF = mF + T * mFd;
            r = xm - mx;
            mx += p[ARC_P_obs_M_l0] * r;
            mv += p[ARC_P_obs_M_l1] * r;
            mF += p[ARC_P_obs_M_l2] * r;
            mFd += p[ARC_P_obs_M_l3] * r;
        }
        law_F = mF, law_Fd = mFd;
    }
    s[ARC_S_obs_P1] = p1, s[ARC_S_obs_P2] = p2, s[ARC_S_obs_F] = f, s[ARC_S_obs_Fd] = fd, s[ARC_S_obs_Fdd] = fdd;
    s[ARC_S_obs_Mx] = mx, s[ARC_S_obs_Mv] = mv, s[ARC_S_obs_MF] = mF, s[ARC_S_obs_MFd] = mFd;
    s[ARC_S_obs_x_prev] = xm, s[ARC_S_obs_seeded] = 1.0;
    law[MEAS_t] = meas[MEAS_t], law[MEAS_x_p] = xm, law[MEAS_v] = meas[MEAS_v];
    law[MEAS_P1] = p1, law[MEAS_P2] = p2, law[MEAS_F_L] = law_F;
    *law_fd = law_Fd;
    *f_out = f;
    *fd_out = fd;
}

/* remember_output: the limited voltage, for the pressure observer's next prediction. */
static void remember_output(const double *p, double *s, double u)
{
    const double umax = p[ARC_P_u_max];
    s[ARC_S_obs_u_prev] = ax_min(ax_max(u, -umax), umax);
}

/* _project_step: one period of Proj(Gamma tau) (Eqs 13-14). */
static double project_step(double th, double inc, double lo, double hi)
{
    double c = th + inc;
    if (c != c)
        c = th;
    return ax_min(ax_max(c, lo), hi);
}

/* The arguments of _valve_input after N. */
typedef struct {
    double P1, P2, h1, h2, ar, ps, pt, dpm, kqx;
} ax_valve;

/* _valve_input: u = N / (k_qx f3(sign N)) [V] (Eq 26, [D9]). */
static double valve_input(double n, const ax_valve *v)
{
    double d1, d2, g1, g2;
    valve_drops(n >= 0.0, v->P1, v->P2, v->ps, v->pt, &d1, &d2);
    g1 = sqrt(ax_max(d1, v->dpm));
    g2 = sqrt(ax_max(d2, v->dpm));
    return n / (v->kqx * (v->h1 * g1 + v->ar * v->h2 * g2));
}

/* arc_core: the ARC law (Eqs 16-27) tracking xs; updates the integral and the estimates; u unlimited [V]. */
static double arc_core(const double *p, double *s, const double *meas, double xs, double xs_d1, double xs_d2,
                       double fl_dot, double *diag)
{
    const double T = p[ARC_P_dt];
    const double A1 = p[ARC_P_A1], A2 = p[ARC_P_A2];
    const double ar = A2 / A1;
    const double x1 = ax_min(ax_max(meas[MEAS_x_p], p[ARC_P_x_min]), p[ARC_P_x_max]);
    const double x2 = meas[MEAS_v], P1 = meas[MEAS_P1], P2 = meas[MEAS_P2], F_L = meas[MEAS_F_L];
    const double th1 = s[ARC_S_theta1], th2 = s[ARC_S_theta2], th3 = s[ARC_S_theta3];
    double integ = s[ARC_S_integ];
    const double w2 = p[ARC_P_w2], w3 = p[ARC_P_w3];
    const ax_alpha2 a = alpha2_terms(p, x2, F_L, xs, xs_d1, integ, th1, th2);
    const double z1 = x2 - xs;
    const double x3b = P1 - ar * P2;
    const double z3 = x3b - a.a2;
    const double phi = A1 * x3b - p[ARC_P_b] * x2 - F_L + p[ARC_P_G] - friction(p[ARC_P_F_fc0], p[ARC_P_eta], x2, 0);
    double x2hat_dot = th1 * phi + th2;
    double a2c_dot, V1, V2, h1, h2, f1, f2, x2c, q, n_a0, n_s, umax, gam1, gam2, gam3, on, u0, dint;
    double th1n, th2n, th3n, u;
    ax_valve valve;
    if (p[ARC_P_obs_M_on] != 0.0) {
        const double xa = s[ARC_S_obs_Mv];
        x2hat_dot = th1 * (A1 * x3b - p[ARC_P_b] * xa - F_L + p[ARC_P_G]
                           - friction(p[ARC_P_F_fc0], p[ARC_P_eta], xa, 0)) + th2;
    }
    a2c_dot = a.d_x2 * x2hat_dot + a.d_fl * fl_dot + a.d_xs * xs_d1 + a.d_xs1 * xs_d2 + a.d_int * z1;
    V1 = p[ARC_P_V01] + A1 * x1, V2 = p[ARC_P_V02] - A2 * x1;   /* chamber_volumes, Eq 2 */
    h1 = 1.0 / V1;
    h2 = 1.0 / V2;
    f1 = h1 * A1 + ar * h2 * A2;
    f2 = h1 + ar * h2;
    x2c = p[ARC_P_dc] != 0.0 ? xs : x2;
    q = -f1 * x2c - f2 * p[ARC_P_C_t] * (P1 - P2);
    n_a0 = -q + (a2c_dot - w2 / w3 * th1 * A1 * a.z2) / th3;
    n_s = -p[ARC_P_k3s1] * z3;
    if (p[ARC_P_h3] != 0.0)
        n_s -= p[ARC_P_h3] * tanh(z3 / p[ARC_P_eps3]);
    valve.P1 = P1, valve.P2 = P2, valve.h1 = h1, valve.h2 = h2, valve.ar = ar;
    valve.ps = p[ARC_P_P_s], valve.pt = p[ARC_P_P_t], valve.dpm = p[ARC_P_dp_min], valve.kqx = p[ARC_P_k_qx];
    umax = p[ARC_P_u_max];
    on = fabs(a.z2) > p[ARC_P_deadzone] ? 1.0 : 0.0;
    gam1 = on * p[ARC_P_gamma_0], gam2 = on * p[ARC_P_gamma_1], gam3 = on * p[ARC_P_gamma_2];
    u0 = valve_input(n_a0 + n_s, &valve);
    if (p[ARC_P_adapt_when_saturated] == 0.0 && (u0 > umax || u0 < -umax)) {
        th1n = th1, th2n = th2, th3n = th3, u = u0;
    } else {
        const double sig = p[ARC_P_sigma];
        const double tau1 = w2 * (a.x2eq - th2) / th1 * a.z2 + (w2 * A1 * a.z2 - w3 * a.d_x2 * phi) * z3;
        const double tau2 = w2 * a.z2 - w3 * a.d_x2 * z3;
        double a2_th_dot, n_a, tau3;
        th1n = project_step(th1, T * (gam1 * tau1 - sig * (th1 - p[ARC_P_theta0_0])), p[ARC_P_theta_min_0],
                            p[ARC_P_theta_max_0]);
        th2n = project_step(th2, T * (gam2 * tau2 - sig * (th2 - p[ARC_P_theta0_1])), p[ARC_P_theta_min_1],
                            p[ARC_P_theta_max_1]);
        a2_th_dot = p[ARC_P_include_theta_dot] * (a.d_th1 * (th1n - th1) + a.d_th2 * (th2n - th2)) / T;
        n_a = n_a0 + a2_th_dot / th3;
        tau3 = w3 * (q + n_a) * z3;
        th3n = project_step(th3, T * (gam3 * tau3 - sig * (th3 - p[ARC_P_theta0_2])), p[ARC_P_theta_min_2],
                            p[ARC_P_theta_max_2]);
        u = valve_input(n_a + n_s, &valve);
    }
    dint = T * z1;
    if (p[ARC_P_int_pos] != 0.0) {
        const double xm = meas[MEAS_x_p];
        dint = s[ARC_S_int_seeded] != 0.0 ? xm - s[ARC_S_int_x_prev] - 0.5 * T * (xs + s[ARC_S_int_xs_prev]) : 0.0;
        s[ARC_S_int_x_prev] = xm, s[ARC_S_int_xs_prev] = xs, s[ARC_S_int_seeded] = 1.0;
    }
    if (!((u > umax && z1 < 0.0) || (u < -umax && z1 > 0.0)))
        integ = integ + dint;
    s[ARC_S_integ] = integ, s[ARC_S_theta1] = th1n, s[ARC_S_theta2] = th2n, s[ARC_S_theta3] = th3n;
    diag[DIAG_xs_dot] = xs, diag[DIAG_xs_ddot] = xs_d1, diag[DIAG_xs_dddot] = xs_d2;
    diag[DIAG_theta1] = th1n, diag[DIAG_theta2] = th2n, diag[DIAG_theta3] = th3n;
    diag[DIAG_FL_dot] = fl_dot;
    diag[DIAG_z1] = z1;
    return u;
}
#endif /* AX_ARC */

#if ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_ARC
/* _arc_step: ARC alone, xs = xd. */
static double kernel(const arfic_ctrl_params *par, double *s, const double *meas, const double *ref, double *diag)
{
    double law[MEAS_LEN], fl_dot, f, fd, u;
    observe(par->p, s, meas, law, &fl_dot, &f, &fd);
    u = arc_core(par->p, s, law, ref[REF_xd_dot], ref[REF_xd_ddot], ref[REF_xd_dddot], fl_dot, diag);
    remember_output(par->p, s, u);
    return u;
}
#endif

#if ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_ARFIC
/* ------------------------------------------------------------------ arfic.fuzzy.kernel */

/* _trapezoid */
static double trapezoid(double x, double a, double b, double c, double d)
{
    if (x < a || x > d)
        return 0.0;
    if (x < b)
        return (x - a) / (b - a);
    if (x <= c)
        return 1.0;
    return (d - x) / (d - c);
}

/* _insert_sorted: insert v into the sorted bp[:n] unless present; the new length. */
static long insert_sorted(double *bp, long n, double v)
{
    long i = n, j;
    while (i > 0 && bp[i - 1] > v)
        i -= 1;
    if (i > 0 && bp[i - 1] == v)
        return n;
    j = n;
    while (j > i) {
        bp[j] = bp[j - 1];
        j -= 1;
    }
    bp[i] = v;
    return n + 1;
}

/* _centroid: the centroid of one output's aggregate; *fired = 0 when none is active. */
static double centroid(const double *packed, long off, double *work, long s0, long impl, long max_t, int *fired)
{
    const double lo = packed[off + FZ_V_lo], hi = packed[off + FZ_V_hi];
    const long nt = (long)packed[off + FZ_V_n_terms], abase = (long)packed[off + FZ_V_work];
    const long tz = s0, bp = s0 + 5 * max_t, uu = bp + 4 * max_t + 2, ww = uu + max_t;
    long na = 0, nb, t, j, k, q;
    double area = 0.0, moment = 0.0, y;
    for (t = 0; t < nt; t++) {
        const double h = work[abase + t];
        const long pi = off + FZ_V_terms + 4 * t;
        double a, b, c, d;
        long r;
        if (h <= 0.0)
            continue;
        a = packed[pi], b = packed[pi + 1], c = packed[pi + 2], d = packed[pi + 3];
        if (d <= lo || a >= hi)
            continue;
        if (impl == IMPL_MIN) {
            b = a + h * (b - a);
            c = d - h * (d - c);
        }
        r = tz + 5 * na;
        work[r] = a, work[r + 1] = b, work[r + 2] = c, work[r + 3] = d, work[r + 4] = h;
        na += 1;
    }
    if (na == 0) {
        *fired = 0;
        return packed[off + FZ_V_fallback];
    }
    work[bp] = lo;
    work[bp + 1] = hi;
    nb = 2;
    for (j = 0; j < na; j++)
        for (k = 0; k < 4; k++) {
            const double v = work[tz + 5 * j + k];
            if (lo < v && v < hi)
                nb = insert_sorted(work + bp, nb, v);
        }
    for (q = 0; q < nb - 1; q++) {
        const double x0 = work[bp + q], x1 = work[bp + q + 1];
        const double xm = 0.5 * (x0 + x1);
        double dx;
        long nl = 0, cur;
        double s_a;
        for (j = 0; j < na; j++) {
            const long r = tz + 5 * j;
            const double a = work[r], d = work[r + 3];
            double b, c, h;
            if (xm <= a || xm >= d)
                continue;
            b = work[r + 1], c = work[r + 2], h = work[r + 4];
            if (xm < b) {
                work[uu + nl] = h * (x0 - a) / (b - a);
                work[ww + nl] = h * (x1 - a) / (b - a);
            } else if (xm <= c) {
                work[uu + nl] = h;
                work[ww + nl] = h;
            } else {
                work[uu + nl] = h * (d - x0) / (d - c);
                work[ww + nl] = h * (d - x1) / (d - c);
            }
            nl += 1;
        }
        if (nl == 0)
            continue;
        dx = x1 - x0;
        if (nl == 1) {
            const double ya = work[uu], yb = work[ww];
            area += 0.5 * dx * (ya + yb);
            moment += dx * (ya * (2.0 * x0 + x1) + yb * (x0 + 2.0 * x1)) / 6.0;
            continue;
        }
        cur = 0;
        for (j = 1; j < nl; j++) {
            const double uj = work[uu + j], uc = work[uu + cur];
            if (uj > uc || (uj == uc && work[ww + j] - uj > work[ww + cur] - uc))
                cur = j;
        }
        s_a = 0.0;
        for (;;) {
            const double uc = work[uu + cur];
            const double sc = work[ww + cur] - uc;
            long best = -1;
            double s_b = 1.0, sbest = sc, xa, xb, ya, yb, seg;
            for (j = 0; j < nl; j++) {
                const double uj = work[uu + j];
                const double sj = work[ww + j] - uj;
                if (sj > sc) {
                    double sv = (uc - uj) / (sj - sc);
                    if (sv < s_a)
                        sv = s_a;
                    if (sv < s_b || (sv == s_b && best >= 0 && sj > sbest)) {
                        s_b = sv;
                        best = j;
                        sbest = sj;
                    }
                }
            }
            xa = x0 + s_a * dx;
            xb = best < 0 ? x1 : x0 + s_b * dx;
            ya = uc + sc * s_a;
            yb = uc + sc * s_b;
            seg = xb - xa;
            area += 0.5 * seg * (ya + yb);
            moment += seg * (ya * (2.0 * xa + xb) + yb * (xa + 2.0 * xb)) / 6.0;
            if (best < 0)
                break;
            cur = best;
            s_a = s_b;
        }
    }
    if (area <= 0.0) {
        *fired = 0;
        return packed[off + FZ_V_fallback];
    }
    y = moment / area;
    if (y < lo)
        y = lo;
    else if (y > hi)
        y = hi;
    *fired = 1;
    return y;
}

/* eval_packed_work: the packed Mamdani system at x_in into out[n_out_len]; returns the flags. */
static int eval_packed_work(const double *packed, long n_packed, const double *x_in, double *out, long n_out_len,
                            double *work)
{
    long n_in, n_out, i, k, t, r, stride, rbase, impl, max_t, s0;
    int flags = 0;
    if (n_packed < FZ_H_LEN || packed[FZ_H_magic] != FZ_MAGIC || packed[FZ_H_version] != FZ_VERSION) {
        for (k = 0; k < n_out_len; k++)
            out[k] = NAN;
        return FLAG_BAD_BLOB;
    }
    n_in = (long)packed[FZ_H_n_in];
    n_out = (long)packed[FZ_H_n_out];
    for (i = 0; i < n_in; i++)
        if (!isfinite(x_in[i]))
            flags |= FLAG_NONFINITE;
    if (flags) {
        for (k = 0; k < n_out; k++)
            out[k] = NAN;
        return flags;
    }
    for (i = 0; i < n_in; i++) {
        const long off = (long)packed[FZ_H_LEN + i];
        const long base = (long)packed[off + FZ_V_work];
        double x = x_in[i];
        if (x < packed[off + FZ_V_lo]) {
            x = packed[off + FZ_V_lo];
            flags |= FLAG_CLAMPED;
        } else if (x > packed[off + FZ_V_hi]) {
            x = packed[off + FZ_V_hi];
            flags |= FLAG_CLAMPED;
        }
        for (t = 0; t < (long)packed[off + FZ_V_n_terms]; t++) {
            const long pi = off + FZ_V_terms + 4 * t;
            work[base + t] = trapezoid(x, packed[pi], packed[pi + 1], packed[pi + 2], packed[pi + 3]);
        }
    }
    for (k = 0; k < n_out; k++) {
        const long off = (long)packed[FZ_H_LEN + n_in + k];
        const long base = (long)packed[off + FZ_V_work];
        for (t = 0; t < (long)packed[off + FZ_V_n_terms]; t++)
            work[base + t] = 0.0;
    }
    stride = 1 + n_in + n_out;
    rbase = (long)packed[FZ_H_rules];
    for (r = 0; r < (long)packed[FZ_H_n_rules]; r++) {
        const long row = rbase + r * stride;
        double fire = 1.0;
        for (i = 0; i < n_in; i++) {
            const long ti = (long)packed[row + 1 + i];
            if (ti >= 0) {
                const double m = work[(long)packed[(long)packed[FZ_H_LEN + i] + FZ_V_work] + ti];
                if (m < fire) {
                    fire = m;
                    if (fire <= 0.0)
                        break;
                }
            }
        }
        fire *= packed[row];
        if (fire <= 0.0)
            continue;
        for (k = 0; k < n_out; k++) {
            const long tk = (long)packed[row + 1 + n_in + k];
            if (tk >= 0) {
                const long idx = (long)packed[(long)packed[FZ_H_LEN + n_in + k] + FZ_V_work] + tk;
                if (fire > work[idx])
                    work[idx] = fire;
            }
        }
    }
    impl = (long)packed[FZ_H_impl];
    max_t = (long)packed[FZ_H_max_terms];
    s0 = (long)packed[FZ_H_work] - (11 * max_t + 2);
    for (k = 0; k < n_out; k++) {
        int fired;
        out[k] = centroid(packed, (long)packed[FZ_H_LEN + n_in + k], work, s0, impl, max_t, &fired);
        if (!fired)
            flags |= FLAG_NO_RULE;
    }
    return flags;
}

/* ------------------------------------------------------------------ arfic.fuzzy.scaling */

/* numpy's maximum/minimum of two floats (a NaN wins). */
static double np_maximum(double a, double b)
{
    if (isnan(a) || isnan(b))
        return isnan(a) ? a : b;
    return a >= b ? a : b;
}

static double np_minimum(double a, double b)
{
    if (isnan(a) || isnan(b))
        return isnan(a) ? a : b;
    return a <= b ? a : b;
}

/* normalise (Eq 10) */
static double normalise(double v, double vmin, double vmax)
{
    const double y = 0.5 + (v - 0.5 * (vmax + vmin)) / (vmax - vmin);
    return np_minimum(np_maximum(y, 0.0), 1.0);
}

/* denormalise (Eq 10) */
static double denormalise(double y, double lo, double hi) { return lo + (hi - lo) * y; }

/* ------------------------------------------------------------------ arfic.control.impedance, .arfic */

/* _fuzzy_gains: (m_c, b_c) of the fuzzy system at (V_c(xd), F_c(F_Ln)) (Eq 10). */
static void fuzzy_gains(const arfic_ctrl_params *par, double *s, double xd, double *m_c, double *b_c)
{
    const double *p = par->p;
    s[ARFIC_S_fz_in_0] = normalise(xd, p[ARFIC_P_v_min], p[ARFIC_P_v_max]);
    s[ARFIC_S_fz_in_0 + 1] = normalise(p[ARFIC_P_F_Ln], p[ARFIC_P_f_min], p[ARFIC_P_f_max]);
    (void)eval_packed_work(par->fuzzy, ARFIC_CTRL_N_FUZZY, s + ARFIC_S_fz_in_0, s + ARFIC_S_fz_out_0, 2,
                           s + ARFIC_S_FZ_WORK);
    *m_c = denormalise(s[ARFIC_S_fz_out_0], p[ARFIC_P_m_min], p[ARFIC_P_m_max]);
    *b_c = denormalise(s[ARFIC_S_fz_out_0 + 1], p[ARFIC_P_b_min], p[ARFIC_P_b_max]);
}

/* _impedance_gains: fixed, or the fuzzy system's re-evaluated only when xd changes. */
static void impedance_gains(const arfic_ctrl_params *par, double *s, double xd, double *m_c, double *b_c)
{
    const double *p = par->p;
    *m_c = p[ARFIC_P_m_c], *b_c = p[ARFIC_P_b_c];
    if (p[ARFIC_P_mode] == IMP_FUZZY) {
        double valid = s[ARFIC_S_fz_valid], vd = s[ARFIC_S_fz_vd];
        *m_c = s[ARFIC_S_m_c], *b_c = s[ARFIC_S_b_c];
        if (valid == 0.0 || xd != vd) {
            fuzzy_gains(par, s, xd, m_c, b_c);
            valid = 1.0, vd = xd;
        }
        s[ARFIC_S_m_c] = *m_c, s[ARFIC_S_b_c] = *b_c, s[ARFIC_S_fz_vd] = vd, s[ARFIC_S_fz_valid] = valid;
    }
}

/* force_deviation: (e_F, de_F) with the continuous deadzone of [D14]. */
static double force_deviation(double F_L, double F_L_dot, double F_Ln, double band, double *e_dot)
{
    const double e = F_L - F_Ln, half = band * fabs(F_Ln);
    *e_dot = F_L_dot;
    if (e > half)
        return e - half;
    if (e < -half)
        return e + half;
    *e_dot = 0.0;
    return 0.0;
}

/* _arfic_step: the impedance layer (Eq 9, [D13]-[D15]) feeding the ARC law. */
static double kernel(const arfic_ctrl_params *par, double *s, const double *meas, const double *ref, double *diag)
{
    const double *p = par->p;
    double law[MEAS_LEN], fl_dot, f_meas, f_meas_dot, m_c, b_c, xs, xs1, xs2, u;
    const double xd = ref[REF_xd_dot], xd1 = ref[REF_xd_ddot], xd2 = ref[REF_xd_dddot];
    observe(p, s, meas, law, &fl_dot, &f_meas, &f_meas_dot);
    impedance_gains(par, s, xd, &m_c, &b_c);
    if (meas[MEAS_t] >= p[ARFIC_P_t_enable]) {
        const double T = p[ARFIC_P_dt], v_lim = p[ARFIC_P_v_lim], a_lim = p[ARFIC_P_a_lim];
        double e_f_dot, e_f = force_deviation(f_meas, f_meas_dot, p[ARFIC_P_F_Ln], p[ARFIC_P_band], &e_f_dot);
        double w, w_dot, decay, w_next, on;
        if (p[ARFIC_P_excess_only] != 0.0 && e_f < 0.0)
            e_f = 0.0, e_f_dot = 0.0;
        w = s[ARFIC_S_w];
        /* impedance_outputs */
        w_dot = (e_f - b_c * w) / m_c;
        xs = xd - w, xs1 = xd1 - w_dot, xs2 = xd2 - (e_f_dot - b_c * w_dot) / m_c;
        /* impedance_advance */
        decay = exp(-b_c / m_c * T);
        w_next = decay * w + (1.0 - decay) * e_f / b_c;
        /* limit_command */
        if (xs1 > a_lim)
            xs1 = a_lim, xs2 = 0.0;
        else if (xs1 < -a_lim)
            xs1 = -a_lim, xs2 = 0.0;
        w_next = ax_min(ax_max(w_next, w + T * (xd1 - a_lim)), w + T * (xd1 + a_lim));
        on = v_lim - 4.0 * AX_EPS * (fabs(xd) + fabs(w));
        if (xs > v_lim || (xs >= on && xs1 > 0.0))
            xs = v_lim, xs1 = 0.0, xs2 = 0.0;
        else if (xs < -v_lim || (xs <= -on && xs1 < 0.0))
            xs = -v_lim, xs1 = 0.0, xs2 = 0.0;
        w_next = ax_min(ax_max(w_next, xd - v_lim), xd + v_lim);
        s[ARFIC_S_w] = w_next;
    } else {
        xs = xd, xs1 = xd1, xs2 = xd2;
    }
    diag[DIAG_m_c] = m_c, diag[DIAG_b_c] = b_c;
    u = arc_core(p, s, law, xs, xs1, xs2, fl_dot, diag);
    remember_output(p, s, u);
    return u;
}
#endif /* ARFIC_CTRL_KERNEL_ARFIC */

#if ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_PI
/* ------------------------------------------------------------------ arfic.control.pi */

/* _pi_step: PI on the velocity error with flow feed-forward and conditional integration. */
static double kernel(const arfic_ctrl_params *par, double *s, const double *meas, const double *ref, double *diag)
{
    const double *p = par->p;
    const double xd = ref[REF_xd_dot];
    const double e = xd - meas[MEAS_v];
    double u_ff = 0.0, integ, u, umax;
    if (p[PI_P_feedforward] != 0.0) {
        double dp, unused;
        if (p[PI_P_dp_ff] > 0.0)
            dp = p[PI_P_dp_ff];
        else
            valve_drops(xd >= 0.0, meas[MEAS_P1], meas[MEAS_P1], p[PI_P_P_s], p[PI_P_P_t], &dp, &unused);
        u_ff = p[PI_P_A1] * xd / (p[PI_P_k_qx] * sqrt(ax_max(dp, p[PI_P_dp_min])));
    }
    integ = s[PI_S_integ];
    u = u_ff + p[PI_P_kp] * e + integ;
    umax = p[PI_P_u_max];
    if (!((u > umax && e > 0.0) || (u < -umax && e < 0.0)))
        s[PI_S_integ] = integ + p[PI_P_ki] * p[PI_P_dt] * e;
    diag[DIAG_xs_dot] = xd, diag[DIAG_xs_ddot] = ref[REF_xd_ddot], diag[DIAG_xs_dddot] = ref[REF_xd_dddot];
    diag[DIAG_z1] = -e;
    return u;
}
#endif

#if ARFIC_CTRL_KERNEL == ARFIC_CTRL_KERNEL_OPEN_LOOP
/* ------------------------------------------------------------------ arfic.schedule, arfic.control.open_loop */

/* schedule_eval: the packed schedule's value at t. */
static double schedule_eval(const double *packed, double t)
{
    const long n = (long)packed[0], y0 = 2 + n;
    long lo = 0, hi = n - 1;
    double w;
    if (n == 1 || t <= packed[2])
        return packed[y0];
    if (t >= packed[1 + n])
        return packed[y0 + n - 1];
    while (hi - lo > 1) {   /* _segment */
        const long mid = (lo + hi) / 2;
        if (packed[2 + mid] <= t)
            lo = mid;
        else
            hi = mid;
    }
    if (packed[1] != INTERP_LINEAR)
        return packed[y0 + lo];
    w = (t - packed[2 + lo]) / (packed[3 + lo] - packed[2 + lo]);
    return packed[y0 + lo] + w * (packed[y0 + lo + 1] - packed[y0 + lo]);
}

/* _open_loop_step: play the valve-voltage schedule. */
static double kernel(const arfic_ctrl_params *par, double *s, const double *meas, const double *ref, double *diag)
{
    (void)s, (void)ref, (void)diag;
    return schedule_eval(par->p + SCHEDULE_AT, meas[MEAS_t]);
}
#endif

/* ------------------------------------------------------------------ the interface (arfic_ctrl.h) */

void arfic_ctrl_init(arfic_ctrl_state *st, const arfic_ctrl_params *par)
{
    st->par = par ? par : arfic_ctrl_scenario();
    arfic_ctrl_reset(st);
}

void arfic_ctrl_reset(arfic_ctrl_state *st)
{
    int i;
    for (i = 0; i < ARFIC_CTRL_N_STATE; i++) {
        st->s[i] = st->par->s0[i];
        st->held[i] = 0.0;
    }
}

int arfic_ctrl_fault(const arfic_ctrl_state *st) { return st->s[CTRL_S_fault] != 0.0; }

double arfic_ctrl_n_replaced(const arfic_ctrl_state *st) { return st->s[CTRL_S_n_replaced]; }

/* controller_step: one period of the kernel in the safety shell; the limited voltage [V]. */
double arfic_ctrl_step(arfic_ctrl_state *st, const double *meas, const double *ref, double *diag_out)
{
    const double *p = st->par->p;
    double *s = st->s;
    double diag_local[DIAG_LEN], m[MEAS_LEN], r[REF_LEN], fault, u, umax;
    double *diag = diag_out ? diag_out : diag_local;
    int i, n_rep = 0;
    for (i = 0; i < DIAG_LEN; i++)
        diag[i] = NAN;      /* a slot the kind does not compute stays NaN */
    for (i = 0; i < MEAS_LEN; i++)
        m[i] = meas[i];
    for (i = 0; i < REF_LEN; i++)
        r[i] = ref[i];
    fault = s[CTRL_S_fault];
    if (fault == 0.0) {
        if (!(isfinite(r[0]) && isfinite(r[1]) && isfinite(r[2]) && isfinite(m[MEAS_t]))) {
            fault = 1.0;
        } else {
            int nonfin, unrecoverable;
            double run;
            n_rep = plausible(p, s, meas, m, &nonfin, &unrecoverable);
            run = n_rep > 0 ? s[CTRL_S_bad_run] + 1.0 : 0.0;
            s[CTRL_S_bad_run] = run;
            s[CTRL_S_n_replaced] += n_rep;
            if (unrecoverable || run >= p[CTRL_P_n_bad] || (nonfin && p[CTRL_P_latch_nonfinite] != 0.0))
                fault = 1.0;
        }
        s[CTRL_S_fault] = fault;
    }
    if (fault != 0.0) {     /* latched: the safe output, no estimates */
        u = p[CTRL_P_u_safe];
    } else {
        if (n_rep > 0)      /* held: the output computed, every controller state kept */
            for (i = 0; i < ARFIC_CTRL_N_STATE; i++)
                st->held[i] = s[i];
        u = kernel(st->par, s, m, r, diag);
        if (n_rep > 0)
            for (i = CTRL_S_LEN; i < ARFIC_CTRL_N_STATE; i++)
                s[i] = st->held[i];
    }
    diag[DIAG_u_raw] = u;
    if (!isfinite(u))
        s[CTRL_S_fault] = 1.0;
    fault = s[CTRL_S_fault];
    diag[DIAG_fault] = fault;
    umax = p[CTRL_P_u_max];
    return fault != 0.0 ? p[CTRL_P_u_safe] : ax_min(ax_max(u, -umax), umax);
}
