/* The actuator in C99: a copy of arfic.plant (dynamics.py, physics.py, loads.py, schedule.py), held equal to
 * the simulator's compiled step bit for bit by tests/export/test_plant_c.py ([D27]).  Each function names
 * the Python function it copies; the equations are edited there first, then here, in the same order of
 * operations (floating-point arithmetic is not associative).
 */
#include <math.h>

#include "arfic_plant.h"

/* No fused multiply-add (as in arfic_ctrl.c): clang honours the standard pragma, gcc contracts only in its
 * GNU modes and needs -ffp-contract=off there. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#define P(name) prm->p[ARFIC_PLANT_P_##name]

/* schedule.schedule_eval: the value of a packed schedule [n, interp, t..., y...] at t. */
static double schedule_eval(const double *s, double t)
{
    int n = (int)s[0];
    int y0 = 2 + n;
    int lo, hi, mid, i;
    double w;
    if (n == 1 || t <= s[2])
        return s[y0];
    if (t >= s[1 + n])
        return s[y0 + n - 1];
    lo = 0;
    hi = n - 1;
    while (hi - lo > 1) {
        mid = (lo + hi) / 2;
        if (s[2 + mid] <= t)
            lo = mid;
        else
            hi = mid;
    }
    i = lo;
    if (s[1] != ARFIC_PLANT_INTERP_LINEAR)
        return s[y0 + i];
    w = (t - s[2 + i]) / (s[3 + i] - s[2 + i]);
    return s[y0 + i] + w * (s[y0 + i + 1] - s[y0 + i]);
}

/* physics.ssqrt: the orifice law's (regularised) signed square root [sqrt(Pa)]. */
static double ssqrt(double d, double d_tr)
{
    if (d_tr > 0.0)
        return d / sqrt(sqrt(d * d + d_tr * d_tr));
    return d >= 0.0 ? sqrt(d) : -sqrt(-d);
}

/* physics.mixture_bulk_modulus: oil with entrained air at gauge pressure P [Pa] ([D21]). */
static double mixture_bulk_modulus(double P, double inv_beta_L, double g0, double inv_n, double p_off)
{
    double pg = P + p_off, q, g, e;
    if (pg <= ARFIC_PLANT_P_GAS_FLOOR) {
        q = 1.0 / ARFIC_PLANT_P_GAS_FLOOR;
        g = inv_n == 1.0 ? g0 * q : g0 * pow(q, inv_n);
        return (1.0 + g) / (inv_beta_L + g * inv_n * q) * (pg * q);
    }
    q = 1.0 / pg;
    g = inv_n == 1.0 ? g0 * q : g0 * pow(q, inv_n);
    e = exp(-P * inv_beta_L);
    return (e + g) / (e * inv_beta_L + g * inv_n * q);
}

static int has_chamber(const arfic_plant_params *prm)
{
    return (int)prm->load[0] == ARFIC_PLANT_LOAD_CYLINDER;
}

/* loads.py: the force kernel of each built-in kind. */
static double load_force(const arfic_plant_params *prm, double xp, double v, double PL, double F_in)
{
    double pen, f;
    switch ((int)prm->load[0]) {
    case ARFIC_PLANT_LOAD_CYLINDER:
        return P(A3) * PL;
    case ARFIC_PLANT_LOAD_SPRING_DAMPER: /* [k, c, x_c] */
        pen = xp - prm->load[3];
        if (pen <= 0.0)
            return 0.0;
        f = prm->load[1] * pen + prm->load[2] * v;
        return f > 0.0 ? f : 0.0;
    default: /* prescribed force */
        return F_in;
    }
}

void arfic_plant_init(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE])
{
    int i;
    for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
        x[i] = prm->x0[i];
}

/* dynamics.exogenous */
void arfic_plant_exogenous(const arfic_plant_params *prm, double t, double exo[ARFIC_PLANT_N_EXO])
{
    exo[0] = (int)prm->load[0] == ARFIC_PLANT_LOAD_SPRING_DAMPER ? 0.0 : schedule_eval(prm->load + 1, t);
    exo[1] = schedule_eval(prm->dist, t);
}

/* dynamics.load_force */
double arfic_plant_load_force(const arfic_plant_params *prm, const double x[ARFIC_PLANT_N_STATE],
                              const double exo[ARFIC_PLANT_N_EXO])
{
    return load_force(prm, x[0], x[1], x[4], exo[0]);
}

/* dynamics.derivatives (with dynamics.orifice_flows, physics.friction, physics.chamber_volumes and
 * physics.valve_drops written in) */
static void derivatives(const arfic_plant_params *prm, const double s[ARFIC_PLANT_N_STATE], double u, double u_L,
                        double f, double k[ARFIC_PLANT_N_STATE])
{
    double xp = s[0], v = s[1], P1 = s[2], P2 = s[3], PL = s[4];
    double A1 = P(A1), A2 = P(A2), A3 = P(A3);
    int cylinder = has_chamber(prm);
    double FL = load_force(prm, xp, v, PL, u_L);
    double Ffc = P(F_fc0) * tanh(P(eta) * v);
    /* Eq 1: m x_p'' = P1 A1 - P2 A2 - b x_p' - F_L + G - F_fc + f */
    double acc = (A1 * P1 - A2 * P2 - P(b) * v - FL + P(G) - Ffc + f) * P(inv_m);
    /* Eqs 2-3: chamber pressures, dP/dt = beta(P)/V (net inflow) */
    double V1 = P(V01) + A1 * xp, V2 = P(V02) - A2 * xp;
    double VL = cylinder ? P(V_L0) - A3 * xp : 1.0;
    double k1, k2, kL = 0.0, r, kq, d1, d2, Q1, Q2, leak, dp_tr = P(dp_transition);
    if (P(air) != 0.0) {
        k1 = mixture_bulk_modulus(P1, P(inv_beta_e), P(air_g0), P(inv_n), P(p_off)) / V1;
        k2 = mixture_bulk_modulus(P2, P(inv_beta_e), P(air_g0), P(inv_n), P(p_off)) / V2;
        if (cylinder)
            kL = mixture_bulk_modulus(PL, P(inv_beta_e), P(air_g0), P(inv_n), P(p_off)) / VL;
    } else {
        r = P(beta_e) / (V1 * V2 * VL);
        k1 = r * V2 * VL;
        k2 = r * V1 * VL;
        kL = r * V1 * V2;
    }
    /* Eqs 3-4: the drive valve's flows */
    kq = P(k_qx) * u;
    if (u >= 0.0) {
        d1 = P(P_s) - P1;
        d2 = P2 - P(P_t);
    } else {
        d1 = P1 - P(P_t);
        d2 = P(P_s) - P2;
    }
    Q1 = kq * ssqrt(d1, dp_tr);
    Q2 = kq * ssqrt(d2, dp_tr);
    leak = P(C_t) * (P1 - P2);
    k[0] = v;
    k[1] = acc;
    k[2] = k1 * (Q1 - A1 * v - leak);
    k[3] = k2 * (-Q2 + A2 * v + leak);
    /* the load chamber ([D18]); other loads hold P_L */
    k[4] = cylinder ? kL * (A3 * v - P(k_qxL) * fabs(u_L) * ssqrt(PL - P(P_t), dp_tr)) : 0.0;
}

void arfic_plant_derivatives(const arfic_plant_params *prm, const double x[ARFIC_PLANT_N_STATE], double u,
                             const double exo[ARFIC_PLANT_N_EXO], double dx[ARFIC_PLANT_N_STATE])
{
    derivatives(prm, x, u, exo[0], exo[1], dx);
}

/* dynamics.rk4_advance */
int arfic_plant_rk4(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE], double u,
                    const double exo[ARFIC_PLANT_N_EXO], double h, int n)
{
    double s[ARFIC_PLANT_N_STATE], y[ARFIC_PLANT_N_STATE], acc[ARFIC_PLANT_N_STATE], k[ARFIC_PLANT_N_STATE];
    double u_L = exo[0], f = exo[1], a, hs;
    int event = ARFIC_PLANT_OK, step = 0, i, j;
    for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
        s[i] = x[i];
    while (event == ARFIC_PLANT_OK && step < n) {
        step++;
        /* the sum is accumulated as k1 + 2 k2 + 2 k3 + k4, left to right */
        for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
            y[i] = s[i];
        for (j = 0; j < 4; j++) {
            derivatives(prm, y, u, u_L, f, k);
            a = j == 3 ? 1.0 : 2.0;
            hs = j == 2 ? h : 0.5 * h;
            for (i = 0; i < ARFIC_PLANT_N_STATE; i++) {
                acc[i] = j == 0 ? k[i] : acc[i] + a * k[i];
                y[i] = s[i] + hs * k[i];
            }
        }
        for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
            s[i] = s[i] + h / 6.0 * acc[i];
        for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
            if (!isfinite(s[i]))
                event = ARFIC_PLANT_DIVERGED;
        if (event == ARFIC_PLANT_OK && (s[0] <= P(x_min) || s[0] >= P(x_max)))
            event = ARFIC_PLANT_STROKE_END;
    }
    for (i = 0; i < ARFIC_PLANT_N_STATE; i++)
        x[i] = s[i];
    return event;
}

int arfic_plant_period(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE], double u,
                       const double exo[ARFIC_PLANT_N_EXO])
{
    return arfic_plant_rk4(prm, x, u, exo, prm->h, prm->substeps);
}
