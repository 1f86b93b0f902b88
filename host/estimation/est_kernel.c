/* The fault estimator's whole per-tick step in one call: the compiled twin of
 * host/estimation/estimator.py's FaultEstimator.step (and of input_variance and
 * host/estimation/latency.py's predict_pose), loaded by host/estimation/est_kernel.py with ctypes.
 *
 * One call does what the numpy reference does in ~300 small numpy calls: the measured flags and
 * gap counts, the bank's prediction and update (bank_kernel.c, linked into the same library), the
 * unknown-input widening of R, the consistency outputs (innovations, variances, NIS, dof, R used),
 * the noise adapter's online tracking (noise.py's phase 2; the start-up window stays numpy), the
 * log-domain hypothesis update with its probability floor (hypothesis.py), the decisions
 * (detection, isolation, recovery, θ settle, severity hold) and the mixture snapshot (mix).
 *
 * Every double operation is the reference's, in the reference's order (numpy reduces 2-6 element
 * rows and einsum sums its 3 hypotheses left to right; exp, log, sin and cos are the C library's in
 * both), so the outputs are bit for bit the reference's (tests/controller/test_est_kernel.py checks
 * every tick of the paper's mission).  Built without contraction into fused multiply-adds and
 * without fast-math.
 *
 * Arguments: tab, an int64 table of addresses (the T_* slots below; est_kernel.py names them in the
 * same order and checks the count with daftc_est_layout), and par, a double table of scalars (P_*).
 * Layouts (C order): X (B, 3, 5), P (B, 3, 5, 5); y, r (B, 6); inputs (B, 2); bool arrays are one
 * byte per entry; integer state arrays int64.  No allocation, no global state.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define NF 3
#define NX 5
#define NY 6

void daftc_bank_predict(long n, long k, const int64_t *rows, double *X, double *P, const double *u,
                        const double *d, double dt, const double *Q, double r, double L, int stall);
void daftc_bank_update(long n, long k, const int64_t *rows, double *X, double *P, const double *y,
                       const double *uw, const double *dw, const double *ug, const double *dg,
                       const double *rr, const double *params, double *innov, double *var,
                       double *hph_out, double *loglik);

static const double PI = 3.141592653589793;

enum {
    /* per call */
    T_Y, T_MEAS, T_UMEAN, T_DMEAN, T_UW, T_DW, T_UG, T_DG, T_RIN, T_Q,
    T_POSE, T_POSE_COV, T_SIGMA_OUT, T_THETA_OUT, T_ZETA_OUT,
    /* bank */
    T_X, T_P, T_BPARAMS, T_BINNOV, T_BVAR, T_BHPH, T_BLOGLIK,
    /* estimator state */
    T_OFF, T_INIT, T_GAP, T_MEASURED, T_SIGMA, T_DETECT_RUN, T_ISO_CAND, T_ISO_RUN, T_ISOLATED,
    T_CLEAR_RUN, T_SEVERE_RUN, T_SETTLE_LEFT, T_ZETA_HOLD, T_INPUT_SIGMA, T_INPUT_TAU, T_R,
    T_R_USED, T_INNOVATION, T_INNOVATION_VAR, T_NIS, T_DOF,
    /* noise adapter */
    T_FROZEN, T_N_NIS, T_N_INVALID, T_N_GATED, T_N_SAMPLES, T_N_SEEN, T_N_LO, T_N_HI,
    T_N_STARTUP_DONE,
    /* scratch */
    T_YBUF, T_RINE, T_RNOW, T_ROWS, T_RUN_ROWS, T_WORK, T_REF, T_FIXED,
    T_COUNT
};

enum {
    P_N, P_DT, P_RHO, P_FLOOR, P_DETECT_P, P_MIN_ZETA, P_DETECT_SAMPLES, P_ISOLATE_P,
    P_ISOLATE_SAMPLES, P_RECOVER_SAMPLES, P_THETA_VAR, P_SETTLE_SAMPLES, P_SEVERE_THRESHOLD,
    P_SEVERE_SAMPLES, P_HAS_NOISE, P_GATE_C, P_KAPPA, P_LAMBDA, P_RIN_MODE, P_BANK_R, P_BANK_L,
    P_COUNT
};

long daftc_est_layout(void) { return (long)T_COUNT * 1000 + P_COUNT; }

#define PTR(type, slot) ((type *)(intptr_t)tab[slot])

/* a wrapped to (-pi, pi], as process_model.wrap_angles and hypothesis.mix */
static double wrap(double a) { return a - 2.0 * PI * ceil((a - PI) / (2.0 * PI)); }

/* np.maximum / np.minimum (NaN propagates from the first argument) */
static double np_max(double a, double b) { return (a >= b || isnan(a)) ? a : b; }
static double np_min(double a, double b) { return (a <= b || isnan(a)) ? a : b; }

/* FaultEstimator._zeta: zeta of every robot into out (B,) */
static void zeta_all(long n, const double *X, const int64_t *iso, const double *hold, double *out) {
    int any = 0;
    for (long b = 0; b < n; b++) any |= iso[b] != 0;
    for (long b = 0; b < n; b++) {
        double z = 0.0;
        if (any) {
            const long j = iso[b] > 1 ? (long)iso[b] : 1;
            const double theta = X[(b * NF + j) * NX + 3];
            if (iso[b] != 0) {
                z = 1.0 - theta;
                z = z < 0.0 ? 0.0 : (z > 1.0 ? 1.0 : z); /* np.clip */
            }
            out[b] = isnan(hold[b]) ? z : hold[b];
        } else {
            out[b] = 0.0;
        }
    }
}

/* The step.  Returns 1 (and changes nothing) when a measured robot needs its filters initialised
 * this tick (the numpy reference does that tick); 0 when the step is done. */
long daftc_est_step(const int64_t *tab, const double *par) {
    const long n = (long)par[P_N];
    const double dt = par[P_DT];
    const double *y_in = PTR(const double, T_Y);
    const uint8_t *meas_in = PTR(const uint8_t, T_MEAS);
    const uint8_t *off = PTR(const uint8_t, T_OFF);
    uint8_t *init = PTR(uint8_t, T_INIT);
    uint8_t *measured = PTR(uint8_t, T_MEASURED);
    double *ybuf = PTR(double, T_YBUF);
    int64_t *rows = PTR(int64_t, T_ROWS);
    int64_t *run_rows = PTR(int64_t, T_RUN_ROWS);

    /* y with the switched-off components NaN; measured = asked & any component finite */
    for (long b = 0; b < n; b++) {
        int fin = 0;
        for (int i = 0; i < NY; i++) {
            const double v = off[i] ? NAN : y_in[b * NY + i];
            ybuf[b * NY + i] = v;
            fin |= isfinite(v);
        }
        const int m = meas_in[b] && fin;
        if (m && !init[b]) return 1;
    }
    long k = 0, kr = 0;
    int64_t *gap = PTR(int64_t, T_GAP);
    for (long b = 0; b < n; b++) {
        int fin = 0;
        for (int i = 0; i < NY; i++) fin |= isfinite(ybuf[b * NY + i]);
        const int m = meas_in[b] && fin;
        measured[b] = (uint8_t)m;
        gap[b] += !m;
        if (init[b]) run_rows[kr++] = b;
        if (m) rows[k++] = b; /* measured implies initialised here */
    }
    double *X = PTR(double, T_X), *P = PTR(double, T_P);
    if (kr > 0)
        daftc_bank_predict(n, kr, kr == n ? NULL : run_rows, X, P, PTR(double, T_UMEAN),
                           PTR(double, T_DMEAN), dt, PTR(double, T_Q), par[P_BANK_R], par[P_BANK_L],
                           (int)PTR(double, T_BPARAMS)[5]);

    /* _unknown_input: the twin's error after a restart with unknown input, decaying */
    long rin_mode = (long)par[P_RIN_MODE]; /* 0 none, 1 (B, 6), 2 (B, 3, 6) */
    const double *rin = PTR(const double, T_RIN);
    double *sig = PTR(double, T_INPUT_SIGMA);
    const double *tau = PTR(const double, T_INPUT_TAU);
    {
        int any = 0, live_any = 0;
        for (long q = 0; q < 2 * n; q++) any |= sig[q] != 0.0;
        if (any)
            for (long b = 0; b < n; b++) live_any |= init[b] && (sig[2 * b] > 0.0 || sig[2 * b + 1] > 0.0);
        if (live_any) {
            double *rine = PTR(double, T_RINE);
            const double rho = par[P_RHO];
            uint8_t *live = PTR(uint8_t, T_FIXED); /* (B,) scratch */
            for (long b = 0; b < n; b++) {
                live[b] = init[b] && (sig[2 * b] > 0.0 || sig[2 * b + 1] > 0.0);
                if (live[b]) {
                    const double f = exp(-dt / tau[b]);
                    sig[2 * b] *= f;
                    sig[2 * b + 1] *= f;
                }
            }
            for (long q = 0; q < 2 * n; q++)
                if (sig[q] < 1e-4) sig[q] = 0.0;
            const int nf = rin_mode == 2 ? NF : 1;
            for (long b = 0; b < n; b++) {
                double extra[NY] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
                if (live[b]) {
                    extra[3] = sig[2 * b] * sig[2 * b];
                    extra[4] = sig[2 * b + 1] * sig[2 * b + 1];
                    const double g = rho * (sig[2 * b] + sig[2 * b + 1]);
                    extra[5] = g * g;
                }
                for (int j = 0; j < nf; j++)
                    for (int i = 0; i < NY; i++) {
                        const long at = (b * nf + j) * NY + i;
                        rine[at] = rin_mode == 0 ? extra[i] : rin[at] + extra[i];
                    }
            }
            if (rin_mode == 0) rin_mode = 1;
            rin = rine;
        }
    }

    double *innovation = PTR(double, T_INNOVATION), *innovation_var = PTR(double, T_INNOVATION_VAR);
    double *nis = PTR(double, T_NIS);
    int64_t *dof = PTR(int64_t, T_DOF);
    for (long q = 0; q < n * NF * NY; q++) innovation[q] = innovation_var[q] = NAN;
    for (long q = 0; q < n * NF; q++) nis[q] = NAN;
    for (long b = 0; b < n; b++) dof[b] = 0;

    double *sigma = PTR(double, T_SIGMA);
    int64_t *isolated = PTR(int64_t, T_ISOLATED);
    const long nb = n; /* for zeta over all robots */
    double *zeta_out = PTR(double, T_ZETA_OUT);
    double *zeta_hold = PTR(double, T_ZETA_HOLD);
    if (k > 0) {
        int64_t *ref = PTR(int64_t, T_REF);
        for (long q = 0; q < k; q++) { /* argmax: the first of the largest */
            const double *s = sigma + rows[q] * NF;
            long a = 0;
            for (int j = 1; j < NF; j++)
                if (s[j] > s[a]) a = j;
            ref[q] = a;
        }
        const double *r = PTR(const double, T_R);
        double *r_used = PTR(double, T_R_USED);
        const double *rnow = r;
        double *rbuf = PTR(double, T_RNOW);
        if (rin_mode == 1) {
            for (long q = 0; q < n * NY; q++) rbuf[q] = r[q] + rin[q];
            rnow = rbuf;
        } else if (rin_mode == 2) {
            for (long b = 0; b < n; b++)
                for (int j = 0; j < NF; j++)
                    for (int i = 0; i < NY; i++)
                        rbuf[(b * NF + j) * NY + i] = r[b * NY + i] + rin[(b * NF + j) * NY + i];
            rnow = rbuf;
        }
        if (rin_mode == 2) {
            for (long q = 0; q < k; q++)
                memcpy(r_used + rows[q] * NY, rnow + (rows[q] * NF + ref[q]) * NY, NY * sizeof(double));
        } else {
            memcpy(r_used, rnow, (size_t)(n * NY) * sizeof(double));
        }
        double bp[7];
        memcpy(bp, PTR(double, T_BPARAMS), sizeof bp);
        bp[6] = rin_mode == 2 ? 1.0 : 0.0;
        double *binnov = PTR(double, T_BINNOV), *bvar = PTR(double, T_BVAR), *bhph = PTR(double, T_BHPH);
        double *loglik = PTR(double, T_BLOGLIK);
        daftc_bank_update(n, k, k == n ? NULL : rows, X, P, ybuf, PTR(double, T_UW), PTR(double, T_DW),
                          PTR(double, T_UG), PTR(double, T_DG), rnow, bp, binnov, bvar, bhph, loglik);
        for (long q = 0; q < k; q++) {
            const long b = rows[q];
            memcpy(innovation + b * NF * NY, binnov + q * NF * NY, NF * NY * sizeof(double));
            memcpy(innovation_var + b * NF * NY, bvar + q * NF * NY, NF * NY * sizeof(double));
            int64_t cnt = 0;
            for (int i = 0; i < NY; i++) cnt += isfinite(ybuf[b * NY + i]) ? 1 : 0;
            dof[b] = cnt;
            for (int j = 0; j < NF; j++) {
                const double *io = binnov + (q * NF + j) * NY, *vo = bvar + (q * NF + j) * NY;
                double s = 0.0;
                for (int i = 0; i < NY; i++) {
                    const double t = isfinite(ybuf[b * NY + i]) ? io[i] * io[i] / vo[i] : 0.0;
                    s = i == 0 ? t : s + t;
                }
                nis[b * NF + j] = s;
            }
        }
        if (par[P_HAS_NOISE] != 0.0) { /* NoiseAdapter.observe, tracking phase (every window done) */
            uint8_t *frozen = PTR(uint8_t, T_FROZEN);
            double *n_nis = PTR(double, T_N_NIS);
            int64_t *n_invalid = PTR(int64_t, T_N_INVALID), *n_gated = PTR(int64_t, T_N_GATED);
            int64_t *n_samples = PTR(int64_t, T_N_SAMPLES);
            uint8_t *seen = PTR(uint8_t, T_N_SEEN);
            const double *lo = PTR(const double, T_N_LO), *hi = PTR(const double, T_N_HI);
            double *rn = PTR(double, T_R); /* the adapter's r is the estimator's r */
            const double c = par[P_GATE_C], kappa = par[P_KAPPA], lam = par[P_LAMBDA];
            const double keep = 1.0 - lam;
            for (long q = 0; q < k; q++) {
                const long b = rows[q];
                const double p_fault = 1.0 - sigma[b * NF];
                frozen[b] = (uint8_t)(p_fault > 0.5 && isolated[b] == 0);
            }
            for (long q = 0; q < k; q++) {
                const long b = rows[q], j = ref[q];
                const int may = !frozen[b];
                for (int i = 0; i < NY; i++) {
                    const long at = b * NY + i;
                    const int okm = isfinite(ybuf[at]);
                    const double nu = binnov[(q * NF + j) * NY + i];
                    double h = bhph[(q * NF + j) * NY + i];
                    if (rin_mode == 2) h = h + rin[(b * NF + j) * NY + i];
                    else if (rin_mode == 1) h = h + rin[at];
                    double nu2 = nu * nu;
                    const int valid = okm && isfinite(nu2 + h) && h >= 0.0;
                    if (!valid) {
                        if (okm) n_invalid[at] += 1;
                        nu2 = 0.0;
                        h = 0.0;
                    }
                    const double r_now = rn[at];
                    const double z = nu2 / (h + r_now);
                    if (valid) n_nis[at] = z;
                    if (valid) seen[at] = 1;
                    const int over = z > c;
                    if (valid && over) n_gated[at] += 1;
                    if (valid && may && !over) {
                        const double e = nu2 / kappa - h;
                        rn[at] = np_min(np_max(keep * r_now + lam * e, lo[at]), hi[at]);
                        n_samples[at] += 1;
                    }
                }
            }
            const uint8_t *done = PTR(const uint8_t, T_N_STARTUP_DONE);
            for (long q = 0; q < k; q++)
                if (!done[rows[q]])
                    for (int j = 0; j < NF; j++) loglik[q * NF + j] = 0.0;
        }
        /* update_probabilities (hypothesis.py) on the k rows, then apply_floor with its shared
         * iteration count */
        const double floor = par[P_FLOOR];
        double *work = PTR(double, T_WORK); /* (k, 3) */
        uint8_t *fixed = PTR(uint8_t, T_FIXED); /* (k, 3) */
        for (long q = 0; q < k; q++) {
            const double *s = sigma + rows[q] * NF;
            double lp[NF];
            for (int j = 0; j < NF; j++) lp[j] = log(s[j]) + loglik[q * NF + j];
            double mx = lp[0];
            for (int j = 1; j < NF; j++)
                if (lp[j] > mx || isnan(lp[j])) mx = isnan(mx) ? mx : lp[j];
            double post[NF];
            for (int j = 0; j < NF; j++) post[j] = exp(lp[j] - mx);
            const double tot = (post[0] + post[1]) + post[2];
            for (int j = 0; j < NF; j++) {
                work[q * NF + j] = post[j] / tot;
                fixed[q * NF + j] = work[q * NF + j] < floor;
            }
        }
        const double low = floor * (1.0 - 1e-12);
        for (int it = 0; it < NF; it++) {
            int again = 0;
            for (long q = 0; q < k; q++) {
                double *o = work + q * NF;
                uint8_t *fx = fixed + q * NF;
                if (it)
                    for (int j = 0; j < NF; j++) fx[j] = fx[j] || o[j] < floor;
                const double count = (double)(fx[0] + fx[1] + fx[2]);
                const double free_mass = 1.0 - floor * count;
                const double free_sum = ((fx[0] ? 0.0 : o[0]) + (fx[1] ? 0.0 : o[1])) + (fx[2] ? 0.0 : o[2]);
                for (int j = 0; j < NF; j++) {
                    o[j] = fx[j] ? floor : o[j] * free_mass / free_sum;
                    again |= o[j] < low;
                }
            }
            if (!again) break;
        }
        for (long q = 0; q < k; q++) memcpy(sigma + rows[q] * NF, work + q * NF, NF * sizeof(double));

        /* _decide */
        int64_t *detect_run = PTR(int64_t, T_DETECT_RUN), *iso_cand = PTR(int64_t, T_ISO_CAND);
        int64_t *iso_run = PTR(int64_t, T_ISO_RUN), *clear_run = PTR(int64_t, T_CLEAR_RUN);
        int64_t *severe_run = PTR(int64_t, T_SEVERE_RUN), *settle_left = PTR(int64_t, T_SETTLE_LEFT);
        const double detect_p = par[P_DETECT_P], min_zeta = par[P_MIN_ZETA], iso_p = par[P_ISOLATE_P];
        const int64_t detect_n = (int64_t)par[P_DETECT_SAMPLES], iso_n = (int64_t)par[P_ISOLATE_SAMPLES];
        const int64_t recover_n = (int64_t)par[P_RECOVER_SAMPLES], settle_n = (int64_t)par[P_SETTLE_SAMPLES];
        const int64_t severe_n = (int64_t)par[P_SEVERE_SAMPLES];
        const double var = par[P_THETA_VAR], severe_th = par[P_SEVERE_THRESHOLD];
        int64_t *iso_new = PTR(int64_t, T_REF); /* ref is no longer needed: (k,) new isolation */
        for (long q = 0; q < k; q++) {
            const long b = rows[q];
            const double *s = sigma + b * NF;
            const double p_fault = 1.0 - s[0];
            int det = p_fault >= detect_p;
            if (min_zeta > 0.0 && det) {
                const long lead = s[1] >= s[2] ? 1 : 2;
                det = det && (1.0 - X[(b * NF + lead) * NX + 3] >= min_zeta);
            }
            detect_run[b] = det ? detect_run[b] + 1 : 0;
            const int detected = detect_run[b] >= detect_n;
            const int right_first = s[1] >= s[2];
            const int64_t cand = right_first ? 1 : 2;
            const int cand_ok = detected && ((right_first ? s[1] : s[2]) >= iso_p);
            const int same = cand == iso_cand[b];
            iso_run[b] = cand_ok ? (same ? iso_run[b] + 1 : 1) : 0;
            iso_cand[b] = cand_ok ? cand : 0;
            int64_t iso = iso_run[b] >= iso_n ? iso_cand[b] : isolated[b];
            clear_run[b] = detected ? 0 : clear_run[b] + 1;
            if (clear_run[b] >= recover_n) iso = 0;
            if (var > 0.0) {
                const int fresh = iso != 0 && iso != isolated[b];
                int64_t settle = fresh ? settle_n : settle_left[b];
                if (iso == 0) settle = 0;
                if (settle > 0) { /* widen_theta: P[b, iso, 3, 3] = max(P33, var) */
                    double *p33 = P + ((b * NF + iso) * NX + 3) * NX + 3;
                    if (var > *p33) *p33 = var;
                }
                settle_left[b] = settle - 1 > 0 ? settle - 1 : 0;
            }
            iso_new[q] = iso;
        }
        for (long q = 0; q < k; q++) isolated[rows[q]] = iso_new[q];
        zeta_all(nb, X, isolated, zeta_hold, zeta_out);
        for (long q = 0; q < k; q++) {
            const long b = rows[q];
            const int severe = isolated[b] != 0 && zeta_out[b] > severe_th;
            severe_run[b] = severe ? severe_run[b] + 1 : 0;
            const double hold = severe_run[b] == severe_n ? zeta_out[b] : zeta_hold[b];
            zeta_hold[b] = isolated[b] != 0 ? hold : NAN;
        }
    }
    zeta_all(nb, X, isolated, zeta_hold, zeta_out);

    /* _snapshot: the probability-weighted pose and covariance (hypothesis.mix), the outputs */
    double *pose = PTR(double, T_POSE), *pose_cov = PTR(double, T_POSE_COV);
    double *sigma_out = PTR(double, T_SIGMA_OUT), *theta_out = PTR(double, T_THETA_OUT);
    for (long b = 0; b < n; b++) {
        const double *s = sigma + b * NF;
        const double *x0 = X + b * NF * NX;
        double d[NF][3];
        for (int j = 0; j < NF; j++) {
            const double *xj = X + (b * NF + j) * NX;
            for (int m = 0; m < 3; m++) d[j][m] = xj[m] - x0[m];
            d[j][2] = wrap(d[j][2]);
        }
        double md[3], dev[NF][3];
        for (int m = 0; m < 3; m++) md[m] = (s[0] * d[0][m] + s[1] * d[1][m]) + s[2] * d[2][m];
        for (int j = 0; j < NF; j++)
            for (int m = 0; m < 3; m++) dev[j][m] = d[j][m] - md[m];
        for (int a = 0; a < 3; a++)
            for (int m = 0; m < 3; m++) {
                double t[NF];
                for (int j = 0; j < NF; j++)
                    t[j] = s[j] * (P[((b * NF + j) * NX + a) * NX + m] + dev[j][a] * dev[j][m]);
                pose_cov[(b * 3 + a) * 3 + m] = (t[0] + t[1]) + t[2];
            }
        for (int m = 0; m < 3; m++) pose[b * 3 + m] = x0[m] + md[m];
        pose[b * 3 + 2] = wrap(pose[b * 3 + 2]);
        for (int j = 0; j < NF; j++) sigma_out[b * NF + j] = s[j];
        theta_out[2 * b] = X[(b * NF + 1) * NX + 3];
        theta_out[2 * b + 1] = X[(b * NF + 2) * NX + 3];
    }
    return 0;
}

/* estimator.input_variance with theta: out (B, 3, 6) from omega0, end, drive0, drive_end (B, 2),
 * theta (B, 3) (a strided view: element (b, j) at theta[b * stride_b + j * stride_j], strides in
 * doubles: the bank's X[:, :, 3] is passed without a copy), sigma_t, kappa (2,) */
void daftc_input_variance(long n, const double *omega0, const double *end, double dt,
                          const double *sigma_t, const double *kappa, double rho, const double *theta,
                          long stride_b, long stride_j, const double *drive0, const double *drive_end,
                          double *out) {
    static const double ON[NF][2] = {{0.0, 0.0}, {1.0, 0.0}, {0.0, 1.0}};
    const double g1 = sigma_t[1] * rho, k1 = kappa[1] * rho;
    for (long b = 0; b < n; b++)
        for (int j = 0; j < NF; j++) {
            const double tm1 = theta[b * stride_b + j * stride_j] - 1.0;
            double se[2], ee[2], sl[2];
            for (int w = 0; w < 2; w++) {
                const double u0 = omega0[2 * b + w], u1 = end[2 * b + w];
                double a = u0 + tm1 * ON[j][w] * drive0[2 * b + w];
                double e = u1 + tm1 * ON[j][w] * drive_end[2 * b + w];
                se[w] = a * u0 > 0.0 ? a : 0.0;
                ee[w] = e * u1 > 0.0 ? e : 0.0;
                sl[w] = (ee[w] - se[w]) / dt;
            }
            double *o = out + (b * NF + j) * NY;
            o[0] = o[1] = o[2] = 0.0;
            for (int w = 0; w < 2; w++) {
                const double a = sigma_t[0] * sl[w], e = kappa[0] * ee[w];
                o[3 + w] = a * a + e * e;
            }
            const double a = g1 * (sl[0] - sl[1]), e = k1 * (ee[0] - ee[1]);
            o[5] = a * a + e * e;
        }
}

/* numpy's float remainder (npy_divmod's mod) */
static double np_remainder(double a, double b) {
    double mod = fmod(a, b);
    if (!b) return mod;
    if (mod) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* latency.predict_pose: out (B, 3) = pose carried over m intervals; mean[i], drive_mean[i] (B, 2)
 * are the addresses of interval i's arrays, dts (m,), scale (B, 2) */
void daftc_predict_pose(long n, const double *pose, const double *scale, long m, const int64_t *means,
                        const int64_t *drives, const double *dts, double r, double L, double *out) {
    const double vg = 0.5 * r, wg = r / (2.0 * L);
    memcpy(out, pose, (size_t)(n * 3) * sizeof(double));
    for (long i = 0; i < m; i++) {
        const double *mean = (const double *)(intptr_t)means[i];
        const double *drive = (const double *)(intptr_t)drives[i];
        const double dt = dts[i];
        for (long b = 0; b < n; b++) {
            const double u0 = mean[2 * b] + (scale[2 * b] - 1.0) * drive[2 * b];
            const double u1 = mean[2 * b + 1] + (scale[2 * b + 1] - 1.0) * drive[2 * b + 1];
            const double v = vg * (u0 + u1), w = wg * (u0 - u1);
            double *o = out + 3 * b;
            o[0] += dt * v * cos(o[2]);
            o[1] += dt * v * sin(o[2]);
            o[2] += dt * w;
        }
    }
    for (long b = 0; b < n; b++) out[3 * b + 2] = np_remainder(out[3 * b + 2] + PI, 2 * PI) - PI;
}

/* motor_model.HealthyMotorTwin.step_parts for B robots: from speeds w0 and their drive part wd0 (B, 2)
 * under duties (B, 2) for one interval -> out (4, B, 2): mean, end, drive_mean, drive_end.
 * supply (B,) battery voltages or NULL (then gain_nom); mp: drive_gain, k_t / r_a, tau_coulomb,
 * damping, omega_max; f: the interval's factors (mean_sum, mean_diff, end_sum, end_diff), the twin's
 * own _factors(dt).  The same operations in the same order as the numpy twin (a + b·(1, −1) is
 * a + b and a − b exactly; x·1.0 and x·(−1.0) are exact). */
static double np_sign(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x)); }
static double np_clip(double x, double lo, double hi) { return np_min(np_max(x, lo), hi); }

void daftc_twin_step(long n, const double *w0, const double *wd0, const double *duty, const double *supply,
                     const double *mp, const double *f, double *out) {
    const double gain_nom = mp[0], kt_ra = mp[1], tau_c = mp[2], damping = mp[3], wmax = mp[4];
    double *mean = out, *end = out + 2 * n, *dmean = out + 4 * n, *dend = out + 6 * n;
    for (long b = 0; b < n; b++) {
        const double gain = supply ? kt_ra * supply[b] : gain_nom;
        double drive[2], force[2];
        for (int w = 0; w < 2; w++) {
            const double dc = np_clip(duty[2 * b + w], -1.0, 1.0);
            drive[w] = gain * dc;
            const double x0 = w0[2 * b + w];
            const int moving = fabs(x0) > 1e-9;
            const int breaks = fabs(drive[w]) > tau_c;
            const double sgn = moving ? np_sign(x0) : np_sign(drive[w]);
            force[w] = (moving || breaks) ? drive[w] - tau_c * sgn : 0.0;
        }
        /* the full speeds (from w0 towards force / damping) and the drive parts (wd0, drive / damping) */
        for (int part = 0; part < 2; part++) {
            const double *x = part ? wd0 + 2 * b : w0 + 2 * b;
            const double i0 = (part ? drive[0] : force[0]) / damping;
            const double i1 = (part ? drive[1] : force[1]) / damping;
            const double m0s = x[0] + x[1] * 1.0, m0d = x[0] + x[1] * -1.0;
            const double mis = i0 + i1 * 1.0, mid = i0 + i1 * -1.0;
            double r[2][2]; /* [mean, end][right, left] */
            for (int t = 0; t < 2; t++) {
                const double s = mis + (m0s - mis) * f[2 * t], d = mid + (m0d - mid) * f[2 * t + 1];
                r[t][0] = 0.5 * (s + d * 1.0);
                r[t][1] = 0.5 * (s + d * -1.0);
            }
            if (part) {
                for (int w = 0; w < 2; w++) {
                    dmean[2 * b + w] = r[0][w];
                    dend[2 * b + w] = r[1][w];
                }
            } else {
                for (int w = 0; w < 2; w++) {
                    mean[2 * b + w] = np_clip(r[0][w], -wmax, wmax);
                    double e = np_clip(r[1][w], -wmax, wmax);
                    if (fabs(drive[w]) <= tau_c && e * w0[2 * b + w] < 0.0) e = 0.0;
                    end[2 * b + w] = e;
                }
            }
        }
    }
}
