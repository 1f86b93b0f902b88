/* The safety filter's screening step in one call (host/control/safety_kernel.py loads it).
 *
 * What host.control.safety_filter.SafetyFilter.step computes with numpy before it knows whether
 * any robot needs a QP, for the B robots at once: the points ahead p, the gradients gR, gL, the
 * nominal wheel speeds eta0 the SMC's duties reach (the motor model), per candidate pair (i, j) the
 * barrier row and whether robot i's nominal violates it ("need"), what each robot publishes on the
 * board (u_obs, cap) and the smallest centre distance between known robots.  The same double
 * operations in the same order as the numpy code (built with -ffp-contract=off -fno-fast-math),
 * numpy's NaN rules for minimum / maximum / clip; cos and sin of the headings come in from numpy.
 * When any row needs a QP the caller runs the numpy filter itself (the plain reference), so a
 * kernel answer only ever decides "nothing to do"; tests/controller/test_safety_kernel.py compares
 * every output with the numpy code to the last bit.
 *
 * Arrays (row-major, float64 unless noted), in the address table tab[]:
 *   0 poses (B,3)  1 cos (B,)  2 sin (B,)  3 eta (B,2)  4 theta (B,2)  5 supply (B,)
 *   6 duty (B,2) int64  7 active (B,) uint8  8 known (B,) uint8
 *   9 board_p (B,2)  10 board_u (B,2)  11 board_cap (B,)  12 board_coop (B,) uint8
 *   13 board_known (B,) uint8  14 board_t_pub (B,)  15 board_age (B,)
 *   outputs: 16 p (B,2)  17 gR (B,2)  18 gL (B,2)  19 eta0 (B,2)  20 need (B,) uint8
 *            21 u_obs (B,2)  22 cap (B,)  23 result (4,): n_need, min_d2 (inf: none), row a, row b
 * par[]: see PAR_* below.
 */
#include <math.h>
#include <stdint.h>

enum { PAR_ELL, PAR_K, PAR_LAT, PAR_R2, PAR_BASE, PAR_MAX_SPEED, PAR_MAX_AGE, PAR_GAMMA,
       PAR_WHEEL_LIMIT, PAR_K_T, PAR_R_A, PAR_TAU_C, PAR_DAMPING, PAR_DECAY, PAR_STEPS, PAR_T,
       PAR_SCREEN, PAR_COUNT };

int daftc_safety_params(void) { return PAR_COUNT; }

static double np_min(double a, double b) { return (a <= b || isnan(a)) ? a : b; }
static double np_max(double a, double b) { return (a >= b || isnan(a)) ? a : b; }
static double clip01(double x) { return np_min(np_max(x, 0.0), 1.0); }

void daftc_safety_screen(const uintptr_t *tab, long n, const double *par) {
    const double *poses = (const double *)tab[0], *cs = (const double *)tab[1], *sn = (const double *)tab[2];
    const double *eta = (const double *)tab[3], *theta = (const double *)tab[4];
    const double *supply = (const double *)tab[5];
    const int64_t *duty = (const int64_t *)tab[6];
    const unsigned char *active = (const unsigned char *)tab[7], *known = (const unsigned char *)tab[8];
    const double *bp = (const double *)tab[9], *bu = (const double *)tab[10], *bcap = (const double *)tab[11];
    const unsigned char *bcoop = (const unsigned char *)tab[12], *bknown = (const unsigned char *)tab[13];
    const double *btpub = (const double *)tab[14], *bage = (const double *)tab[15];
    double *p = (double *)tab[16], *gR = (double *)tab[17], *gL = (double *)tab[18];
    double *eta0 = (double *)tab[19];
    unsigned char *need = (unsigned char *)tab[20];
    double *uobs = (double *)tab[21], *cap = (double *)tab[22], *res = (double *)tab[23];
    const double ell = par[PAR_ELL], k = par[PAR_K], lat = par[PAR_LAT];
    const double kt = par[PAR_K_T], ra = par[PAR_R_A], tauc = par[PAR_TAU_C], damping = par[PAR_DAMPING];
    const double decay = par[PAR_DECAY], steps = par[PAR_STEPS];
    long i, j;
    for (i = 0; i < n; i++) {
        double c = cs[i], s = sn[i];
        p[2 * i] = poses[3 * i] + ell * c;
        p[2 * i + 1] = poses[3 * i + 1] + ell * s;
        gR[2 * i] = k * (c - lat * s);
        gR[2 * i + 1] = k * (s + lat * c);
        gL[2 * i] = k * (c + lat * s);
        gL[2 * i + 1] = k * (s - lat * c);
        double gain = kt * supply[i] / ra;
        for (int w = 0; w < 2; w++) {  /* SafetyFilter.predict */
            double drive = gain * theta[2 * i + w] * ((double)duty[2 * i + w] / steps);
            double sg = drive > 0.0 ? 1.0 : drive < 0.0 ? -1.0 : drive;  /* np.sign */
            double net = fabs(drive) > tauc ? drive - tauc * sg : 0.0;
            double ss = net / damping;
            eta0[2 * i + w] = ss + (eta[2 * i + w] - ss) * decay;
        }
        uobs[2 * i] = gR[2 * i] * eta[2 * i] + gL[2 * i] * eta[2 * i + 1];
        uobs[2 * i + 1] = gR[2 * i + 1] * eta[2 * i] + gL[2 * i + 1] * eta[2 * i + 1];
        cap[i] = clip01(np_min(theta[2 * i], theta[2 * i + 1]));
        need[i] = 0;
    }
    long n_need = 0;
    if (par[PAR_SCREEN] != 0.0) {
        const double r2 = par[PAR_R2], base = par[PAR_BASE], vmaxs = par[PAR_MAX_SPEED];
        const double max_age = par[PAR_MAX_AGE], g = par[PAR_GAMMA], wl = par[PAR_WHEEL_LIMIT];
        const double t = par[PAR_T];
        for (i = 0; i < n; i++) {
            if (!active[i]) continue;
            double u0x = gR[2 * i] * eta0[2 * i] + gL[2 * i] * eta0[2 * i + 1];
            double u0y = gR[2 * i + 1] * eta0[2 * i] + gL[2 * i + 1] * eta0[2 * i + 1];
            double lim0 = wl * clip01(theta[2 * i]), lim1 = wl * clip01(theta[2 * i + 1]);
            double vmax = hypot(gR[2 * i], gR[2 * i + 1]) * lim0 + hypot(gL[2 * i], gL[2 * i + 1]) * lim1;
            vmax = np_max(vmax, hypot(u0x, u0y));
            double ci = cap[i];
            for (j = 0; j < n && !need[i]; j++) {
                if (j == i || !bknown[j]) continue;
                double ex = p[2 * i] - bp[2 * j], ey = p[2 * i + 1] - bp[2 * j + 1];
                double dd = ex * ex + ey * ey;
                if (!(dd < r2)) continue;
                double age = np_min(t - btpub[j] + bage[j], max_age);
                double D = base + vmaxs * age;
                double h = dd - D * D;
                double cj = bcap[j], tot = ci + cj;
                double share = tot > 0 ? ci / (tot > 0 ? tot : 1.0) : 0.5;
                double wi = bcoop[j] ? share : 1.0;
                double uj = 2.0 * (ex * bu[2 * j] + ey * bu[2 * j + 1]);
                double rhs = -wi * g * h + np_max(0.0, uj - (1.0 - wi) * g * h);
                double lhs0 = 2.0 * (ex * u0x + ey * u0y);
                if (rhs > -2.0 * sqrt(dd) * vmax && lhs0 < rhs) need[i] = 1;
            }
            n_need += need[i];
        }
    }
    /* SafetyFilter._record_distance: np.argmin over the known rows' d2 (diagonal inf): the first
     * smallest in row-major order, or the first NaN; -1 when every d2 is inf (the caller then takes
     * argmin's answer, the first diagonal entry) */
    double best = INFINITY;
    long ba = -1, bb = -1;
    for (i = 0; i < n; i++) {
        if (!known[i]) continue;
        for (j = 0; j < n; j++) {
            if (j == i || !known[j]) continue;
            double dx = poses[3 * i] - poses[3 * j], dy = poses[3 * i + 1] - poses[3 * j + 1];
            double d2 = dx * dx + dy * dy;
            if (isnan(d2)) { best = d2; ba = i; bb = j; goto done; }
            if (d2 < best) { best = d2; ba = i; bb = j; }
        }
    }
done:
    res[0] = (double)n_need;
    res[1] = best;
    res[2] = (double)ba;
    res[3] = (double)bb;
}
