/* The agents' control law for B robots in one call (host/team/batch_kernel.py).
 *
 * Per active row: the formation reference (host.control.formation.robot_reference), the Kanayama
 * tracker and the inverse kinematics (host.control.tracker), e = η_out − η_υ, γ from the row's own
 * error mailbox (the neighbours' e_j the team bus delivered to this agent, host.team.agent), the
 * duty rate limit (host.control.smc.duty_bounds) and the distributed SMC with the inverse motor
 * model (host.control.smc.DistributedSmc.step, host.control.motor_model.duty_for_torque), each
 * wheel's own (wheel (B, 2, 4): gain numerator, gain denominator, damping, Coulomb friction; the
 * nominal motor's k_t, r_a, damping, tau_coulomb for a robot without calibration).
 *
 * The same double operations in the same order as the scalar Python (the per-agent reference),
 * with the C library's cos, sin, atan2, sqrt and remainder, which are the ones Python's math module
 * calls: built without FMA contraction and without fast-math, the results are the per-agent ones
 * bit for bit (tests/controller/test_batch_equivalence.py).  Python's min/max keep the first
 * argument on ties; PMIN/PMAX do the same (it matters for signed zeros).
 *
 * Shapes (B robots of the batch, R rows of the bus's mailboxes, D the largest neighbour count,
 * N active rows): rows (N,) int64; path (N or 1, 9) = x, y, dx, dy, ddx, ddy, psi, psi_rate,
 * psi_acc; rate, blend_start, supply (B,); off_from, off_to, eta_out, theta, int_e, int_g,
 * prev_ref (B, 2); last_duty (B, 2) int64; has_prev (B,) uint8; poses (B, 3); mailbox values
 * (R, R, 2) and the weight of each entry (R, R) [receiver, sender] (the agents' rule for which
 * neighbour messages count and how much, host.team.agent rule 9: 0 = left out); recv (B,) int64;
 * nb_cols (B, D) int64; nb_w (B, D) the a_ij; nb_real (B, D) uint8; wheel (B, 2, 4); out (B, OUT_COLS).
 */
#include <math.h>
#include <stdint.h>

#define PMAX(a, b) (((b) > (a)) ? (b) : (a))
#define PMIN(a, b) (((b) < (a)) ? (b) : (a))

enum {
    P_T, P_TRANSITION, P_KX, P_KY, P_KPHI, P_VMAX, P_R, P_L, P_WLIMIT, P_C, P_LAM, P_BETA, P_K, P_PHI,
    P_TAU_LIMIT, P_THETA_MIN, P_COMPENSATE, P_ANTI_WINDUP, P_CV, P_RHO, P_M11, P_M12,
    P_DT, P_MAX_STEP, P_STEPS, P_BOUNDS, P_TWO_PI, P_COUNT
};

/* out columns: reference x, y, phi, v, omega; eta_ref R, L; e R, L; gamma R, L; torque R, L; duty R, L */
#define OUT_COLS 15

static double sat(double x) { return x < -1.0 ? -1.0 : (x > 1.0 ? 1.0 : x); }

/* w: this wheel's (gain numerator, gain denominator, damping, Coulomb friction) */
static double duty_for_torque(double tau, double omega, double theta, double hint, double supply,
                              const double *w) {
    double sgn = omega != 0.0 ? copysign(1.0, omega) : (hint != 0.0 ? copysign(1.0, hint) : 0.0);
    double needed = tau + w[2] * omega + w[3] * sgn;
    double gain = w[0] * supply / w[1];
    double duty = needed / (gain * theta);
    return duty < -1.0 ? -1.0 : (duty > 1.0 ? 1.0 : duty);
}

static void bounds_of(int64_t d, double max_step, double steps, double *lo, double *hi) {
    double a = (double)d - max_step, b = (double)d + max_step;
    double m0 = PMIN(0.0, a), m1 = PMAX(0.0, b);
    *lo = PMAX(m0, -steps) / steps;
    *hi = PMIN(m1, steps) / steps;
}

int daftc_team_law_params(void) { return P_COUNT; }
int daftc_team_law_out_cols(void) { return OUT_COLS; }

void daftc_team_law(long n_active, const int64_t *rows, const double *path, long path_per_row,
                    const double *rate, const double *off_from, const double *off_to,
                    const double *blend_start, const double *poses, const double *eta_out,
                    const double *theta, const double *supply, const int64_t *last_duty,
                    double *int_e, double *int_g, double *prev_ref, uint8_t *has_prev,
                    long n_bus, const double *mb_values, const double *mb_weight,
                    const int64_t *recv, long deg, const int64_t *nb_cols, const double *nb_w,
                    const uint8_t *nb_real, const double *wheel, const double *p, double *out) {
    const double dt = p[P_DT], T = p[P_TRANSITION];
    for (long i = 0; i < n_active; i++) {
        const long k = (long)rows[i];
        const double *ps = path + (path_per_row ? 9 * i : 0);
        double *o = out + OUT_COLS * k;
        /* the formation offset, blended after a change (RobotAgent.offset) */
        double w = 1.0;
        if (!(T <= 0.0)) {
            double q = (p[P_T] - blend_start[k]) / T;
            q = PMAX(q, 0.0);
            w = PMIN(q, 1.0);
        }
        const double *a = off_from + 2 * k, *b = off_to + 2 * k;
        double fwd = a[0] + w * (b[0] - a[0]), left = a[1] + w * (b[1] - a[1]);
        /* robot_reference */
        double psi = ps[6];
        double c = cos(psi), sn = sin(psi);
        double qx = c * fwd - sn * left, qy = sn * fwd + c * left;
        double rx = ps[0] + qx, ry = ps[1] + qy;
        double w1 = ps[7], w2 = ps[8];
        double dx = ps[2] - w1 * qy, dy = ps[3] + w1 * qx;
        double n2 = dx * dx + dy * dy;
        double rphi, rv, rw;
        if (n2 < 1e-18) {
            rphi = psi; rv = 0.0; rw = 0.0;
        } else {
            double ddx = ps[4] - w2 * qy - w1 * w1 * qx;
            double ddy = ps[5] + w2 * qx - w1 * w1 * qy;
            rphi = atan2(dy, dx);
            rv = sqrt(n2) * rate[k];
            rw = (dx * ddy - dy * ddx) / n2 * rate[k];
        }
        /* kanayama */
        const double *pose = poses + 3 * k;
        double ex0 = rx - pose[0], ey0 = ry - pose[1];
        double cp = cos(pose[2]), sp = sin(pose[2]);
        double ex = cp * ex0 + sp * ey0;
        double ey = -sp * ex0 + cp * ey0;
        double ephi = remainder(rphi - pose[2], p[P_TWO_PI]);
        double v = rv * cos(ephi) + p[P_KX] * ex;
        double om = rw + rv * (p[P_KY] * ey + p[P_KPHI] * sin(ephi));
        v = PMAX(v, -p[P_VMAX]);
        v = PMIN(v, p[P_VMAX]);
        /* wheel_speeds */
        double r = p[P_R], L = p[P_L], limit = p[P_WLIMIT];
        double wr = (v + L * om) / r, wl = (v - L * om) / r;
        double peak = PMAX(fabs(wr), fabs(wl));
        if (peak > limit) {
            double s = limit / peak;
            wr = wr * s;
            wl = wl * s;
        }
        /* e and γ from this agent's own mailbox row, in its neighbours' order */
        const double *eta = eta_out + 2 * k;
        double e0 = eta[0] - wr, e1 = eta[1] - wl;
        double g0 = 0.0, g1 = 0.0;
        const long me = (long)recv[k];
        for (long d = 0; d < deg; d++) {
            if (!nb_real[k * deg + d])
                continue;
            long j = (long)nb_cols[k * deg + d];
            long cell = me * n_bus + j;
            if (!(mb_weight[cell] != 0.0))
                continue;
            double aw = nb_w[k * deg + d] * mb_weight[cell];  /* a_ij times the message's weight */
            g0 += aw * (e0 - mb_values[2 * cell]);
            g1 += aw * (e1 - mb_values[2 * cell + 1]);
        }
        /* DistributedSmc.step */
        double *pr = prev_ref + 2 * k;
        double rd0 = 0.0, rd1 = 0.0;
        if (has_prev[k]) {
            rd0 = (wr - pr[0]) / dt;
            rd1 = (wl - pr[1]) / dt;
        }
        pr[0] = wr; pr[1] = wl;
        has_prev[k] = 1;
        double *ie = int_e + 2 * k, *ig = int_g + 2 * k;
        double ie0 = ie[0] + e0 * dt, ie1 = ie[1] + e1 * dt, ig0 = ig[0] + g0 * dt, ig1 = ig[1] + g1 * dt;
        double C = p[P_C], lam = p[P_LAM], beta = p[P_BETA], K = p[P_K], phi = p[P_PHI];
        double s0 = C * e0 + lam * ie0 + beta * ig0;
        double s1 = C * e1 + lam * ie1 + beta * ig1;
        double a0 = rd0 - (lam * e0 + beta * g0 + K * sat(s0 / phi)) / C;
        double a1 = rd1 - (lam * e1 + beta * g1 + K * sat(s1 / phi)) / C;
        double w0 = eta[0], wq = eta[1];
        double gv = p[P_CV] * p[P_RHO] * (w0 - wq);
        double lim = p[P_TAU_LIMIT];
        double t0 = gv * wq + p[P_M11] * a0 + p[P_M12] * a1;
        double t1 = -gv * w0 + p[P_M12] * a0 + p[P_M11] * a1;
        t0 = t0 < -lim ? -lim : (t0 > lim ? lim : t0);
        t1 = t1 < -lim ? -lim : (t1 > lim ? lim : t1);
        double th0 = 1.0, th1 = 1.0;
        if (p[P_COMPENSATE] != 0.0) {
            const double *th = theta + 2 * k;
            double m0 = PMAX(th[0], p[P_THETA_MIN]), m1 = PMAX(th[1], p[P_THETA_MIN]);
            th0 = PMIN(m0, 1.0);
            th1 = PMIN(m1, 1.0);
        }
        double d0 = duty_for_torque(t0, w0, th0, wr, supply[k], wheel + 8 * k);
        double d1 = duty_for_torque(t1, wq, th1, wl, supply[k], wheel + 8 * k + 4);
        int held0 = fabs(d0) >= 1.0, held1 = fabs(d1) >= 1.0;
        if (p[P_BOUNDS] != 0.0) {
            double lo0, hi0, lo1, hi1;
            bounds_of(last_duty[2 * k], p[P_MAX_STEP], p[P_STEPS], &lo0, &hi0);
            bounds_of(last_duty[2 * k + 1], p[P_MAX_STEP], p[P_STEPS], &lo1, &hi1);
            if (d0 < lo0 || d0 > hi0) { d0 = d0 < lo0 ? lo0 : hi0; held0 = 1; }
            if (d1 < lo1 || d1 > hi1) { d1 = d1 < lo1 ? lo1 : hi1; held1 = 1; }
        }
        if (p[P_ANTI_WINDUP] != 0.0) {
            if (held0) { ie0 = ie[0]; ig0 = ig[0]; }
            if (held1) { ie1 = ie[1]; ig1 = ig[1]; }
        }
        ie[0] = ie0; ie[1] = ie1; ig[0] = ig0; ig[1] = ig1;
        o[0] = rx; o[1] = ry; o[2] = rphi; o[3] = rv; o[4] = rw;
        o[5] = wr; o[6] = wl; o[7] = e0; o[8] = e1; o[9] = g0; o[10] = g1;
        o[11] = t0; o[12] = t1; o[13] = d0; o[14] = d1;
    }
}

/* The same call with its arrays as one table of addresses (one foreign-call argument instead of 25:
 * ctypes converts each argument on every call).  a[] in the order of daftc_team_law's pointers:
 * rows, path, rate, off_from, off_to, blend_start, poses, eta_out, theta, supply, last_duty, int_e,
 * int_g, prev_ref, has_prev, mb_values, mb_weight, recv, nb_cols, nb_w, nb_real, wheel, p, out. */
void daftc_team_law_packed(const uintptr_t *a, long n_active, long path_per_row, long n_bus, long deg) {
    daftc_team_law(n_active, (const int64_t *)a[0], (const double *)a[1], path_per_row,
                   (const double *)a[2], (const double *)a[3], (const double *)a[4], (const double *)a[5],
                   (const double *)a[6], (const double *)a[7], (const double *)a[8], (const double *)a[9],
                   (const int64_t *)a[10], (double *)a[11], (double *)a[12], (double *)a[13],
                   (uint8_t *)a[14], n_bus, (const double *)a[15], (const double *)a[16],
                   (const int64_t *)a[17], deg, (const int64_t *)a[18], (const double *)a[19],
                   (const uint8_t *)a[20], (const double *)a[21], (const double *)a[22], (double *)a[23]);
}

/* The weight of every error-mailbox entry, host.team.neighbours.NeighbourWeights.matrix with the same
 * double operations (so the same floats): cells entries of the bus's (R, R) mailbox arrays, a[] =
 * times (double, NaN: no sample time), ticks (int64), has (uint8), out (double); q = (now, full,
 * max_age, max_age - full); oldest: the oldest tick an unstamped entry may carry (the tick rule).
 * out = 0 where nothing was delivered; 1 / 0 by the tick rule where unstamped; else w(now - time):
 * 1 up to full, 0 from max_age, (max_age - age) / (max_age - full) between. */
void daftc_mailbox_weights(const uintptr_t *a, long cells, long oldest, const double *q) {
    const double *times = (const double *)a[0];
    const int64_t *ticks = (const int64_t *)a[1];
    const uint8_t *has = (const uint8_t *)a[2];
    double *out = (double *)a[3];
    const double now = q[0], full = q[1], max_age = q[2], span = q[3];
    for (long i = 0; i < cells; ++i) {
        if (!has[i]) {
            out[i] = 0.0;
        } else if (times[i] != times[i]) {
            out[i] = ticks[i] >= oldest ? 1.0 : 0.0;
        } else {
            const double age = now - times[i];
            out[i] = age <= full ? 1.0 : (age >= max_age ? 0.0 : (max_age - age) / span);
        }
    }
}

/* The team bus's delivery of one error batch (host.team.bus.TeamBus._deliver_errors, its numpy writes
 * for a scalar tick and sample time): for each of pairs (sender index src[i], mailbox cell flat[i] =
 * receiver row * R + sender row), the cell gets values[src[i]] (2 doubles), tick, has = 1 and the
 * sample time t (NaN: none).  a[] = src (int64), flat (int64), values (N, 2), err_value (R * R, 2),
 * err_tick (int64), err_has (uint8), err_time (double).  The cells are distinct (distinct senders). */
void daftc_deliver_errors(const uintptr_t *a, long pairs, long tick, double t) {
    const int64_t *src = (const int64_t *)a[0], *flat = (const int64_t *)a[1];
    const double *values = (const double *)a[2];
    double *err_value = (double *)a[3], *err_time = (double *)a[6];
    int64_t *err_tick = (int64_t *)a[4];
    uint8_t *err_has = (uint8_t *)a[5];
    for (long i = 0; i < pairs; ++i) {
        const int64_t s = src[i], f = flat[i];
        err_value[2 * f] = values[2 * s];
        err_value[2 * f + 1] = values[2 * s + 1];
        err_tick[f] = (int64_t)tick;
        err_has[f] = 1;
        err_time[f] = t;
    }
}
