/* quadadapt's compiled fast path: the built-in control law (quadadapt/control/law.py, with the
 * Euler angles and J2 of control/kinematics.py and the float helpers of control/xp.py), the
 * mixer's saturation policy (control/mixer.py), the paper's adaptation law
 * (estimators/paper.py), the recorder's per-update bookkeeping (sim/recorder.py), in the order
 * of sim/loop.py, and the single flight's callback (the write of ctrl and the divergence
 * pre-check of sim/flight.py; the batch's pre-check is sim/monitor.py), installed as
 * mjcb_control through a ctypes function pointer. Every Python file named here is in
 * quadadapt.sim.compiled.REFERENCE_FILES, and the reverse (both checked by the tests).
 *
 * The Python code is the reference; this file transcribes it expression by expression, in the
 * same order of operations and with the same libm calls (atan2, asin, sin, cos, sqrt, fmod with
 * the floor-mod of Python's %), so that both give the same numbers. Compile with
 * -ffp-contract=off (no fused multiply-add) and without -ffast-math, or they will not.
 *
 * One update per control period, like the Python callback: each flight's state counts the
 * callback's invocations and updates on the first of every period (RK4 calls it four times per
 * step). A flight's state is found from mjData: one flight (mode 0) compares the mjData pointer;
 * a mujoco.batch (mode 1) stores the simulation's index in d->userdata[0], which is part of the
 * state rows the batch swaps into its per-thread mjData.
 *
 * The per-period divergence test runs here as a conservative pre-check at the start of the next
 * update: a flight that may have diverged stops updating (stop_at) and Python re-flies the block
 * from a saved state up to that period and applies the exact test (sim/monitor.py).
 *
 * No MuJoCo function is called: the library is not linked, only its headers' structs are used,
 * so the compiled file is cached per MuJoCo version (the layout of mjData is per version).
 */
#include <math.h>
#include <stddef.h>
#include <mujoco/mujoco.h>

#define QA_REF_WIDTH 11 /* t, pos_d (3), vel_d (3), acc_d (3), yaw_d */
#define QA_LOG_WIDTH 66 /* recorder.LOG_COLUMNS + lyapunov_v, in that order */

typedef struct {
  /* ---- configuration, written once by Python ---- */
  long long q0, v0;
  long long rotor_ids[4];
  long long act_adr[4];        /* actuator state of each rotor (motor lag); -1: none */
  long long calls_per_period;  /* mjcb_control invocations per control period */
  long long limited, adapt, corrected, projection, pause_on_saturation, tilt_limited, decimation;
  double f_min, f_max;
  double inv_cols[4][4];       /* inv_cols[j][i] = M^-1[i][j] (mixer._inverse_columns) */
  double m_rows[4][4];         /* M (mixer.matrix_rows) */
  double mass, drag_kt, gravity, dt;
  double kp[3], kd[3], k_eta[3], alpha, tilt_lim;
  double af[6], rf[6];         /* command filters: p00 p01 p10 p11 g0 g1 */
  double g1, g2, w1_bound, w2_min[3], w2_max[3];
  double true_w1[3], true_diag[3];
  double max_err, max_rate, cos_tilt_min;
  /* ---- the block, written by Python before each step call ---- */
  double *ref;                 /* (block_len, QA_REF_WIDTH) */
  double *log;                 /* (log_cap, QA_LOG_WIDTH) */
  long long block_start, block_len, log_cap, no_check_at, data_addr;
  /* ---- state ---- */
  double ang_x[3], ang_xd[3], rate_x[3], rate_xd[3], w1[3], w2[3];
  double pos_err2, rate_err2, max_thrust;
  long long saturated, updates, adapting, k, calls, log_rows, stop_at, error;
} qa_flight;

static qa_flight *g_flights = NULL;
static long long g_n = 0, g_mode = 0;

long long qa_sizeof_flight(void) { return (long long)sizeof(qa_flight); }
long long qa_log_width(void) { return QA_LOG_WIDTH; }
long long qa_header_version(void) { return mjVERSION_HEADER; }

void qa_install(qa_flight *flights, long long n, long long mode) {
  g_flights = flights;
  g_n = n;
  g_mode = mode;
}

/* Python's min(a, b) / max(a, b): the first argument unless the second compares smaller/larger. */
static inline double py_min(double a, double b) { return (b < a) ? b : a; }
static inline double py_max(double a, double b) { return (b > a) ? b : a; }
/* xp.FLOAT.clip: min(max(x, lo), hi). */
static inline double clip(double x, double lo, double hi) { return py_min(py_max(x, lo), hi); }
/* Python's float %: the result takes the sign of the divisor. */
static inline double py_mod(double a, double b) {
  double m = fmod(a, b);
  if (m != 0.0) {
    if ((b < 0.0) != (m < 0.0)) m += b;
  } else {
    m = copysign(0.0, b);
  }
  return m;
}
static inline double wrap_angle(double a) { return M_PI - py_mod(M_PI - a, 2.0 * M_PI); }

/* xp._max_scale_float */
static double max_scale(const double base[4], const double delta[4], double f_min, double f_max) {
  double k = INFINITY;
  for (int i = 0; i < 4; i++) {
    double b = base[i], d = delta[i];
    if (d > 0.0) k = py_min(k, (f_max - b) / d);
    else if (d < 0.0) k = py_min(k, (f_min - b) / d);
  }
  return py_min(py_max(k, 0.0), 1.0);
}

/* The conservative part of the divergence test, at a period's end (sim/flight.py, sim/monitor.py). */
static int suspect(const qa_flight *f, const mjData *d, const double *ref) {
  const double *q = d->qpos + f->q0, *v = d->qvel + f->v0;
  if (d->warning[mjWARN_BADQACC].number > 0) return 1;
  if (d->warning[mjWARN_BADCTRL].number > 0) return 1;  /* a non-finite rotor command */
  for (int i = 0; i < 7; i++) if (!isfinite(q[i]) || fabs(q[i]) > 1e300) return 1;
  for (int i = 0; i < 6; i++) if (!isfinite(v[i]) || fabs(v[i]) > 1e300) return 1;
  double ex = ref[1] - q[0], ey = ref[2] - q[1], ez = ref[3] - q[2];
  if (!(sqrt(ex * ex + ey * ey + ez * ez) <= f->max_err)) return 1;
  double p = v[3], qq = v[4], r = v[5];
  if (!(sqrt(p * p + qq * qq + r * r) <= f->max_rate)) return 1;
  double x = q[4], y = q[5];
  if (!(1.0 - 2.0 * (x * x + y * y) >= f->cos_tilt_min)) return 1;
  return 0;
}

static void filter_advance(const double c[6], double x[3], double xd[3], const double target[3]) {
  for (int i = 0; i < 3; i++) {
    double x0 = x[i], xd0 = xd[i];
    x[i] = c[0] * x0 + c[1] * xd0 + c[4] * target[i];
    xd[i] = c[2] * x0 + c[3] * xd0 + c[5] * target[i];
  }
}

/* One update: law.ControlLaw.update, mixer.mix_components, the write of ctrl, PaperLaw.update
 * and Recorder.record, in that order (sim/loop.py). */
static void update(qa_flight *f, mjData *d, const double *ref) {
  const double *qp = d->qpos + f->q0, *qv = d->qvel + f->v0;
  const double t = d->time;
  const double px = qp[0], py = qp[1], pz = qp[2];
  const double qw = qp[3], qx = qp[4], qy = qp[5], qz = qp[6];
  const double vx = qv[0], vy = qv[1], vz = qv[2];
  const double p = qv[3], q = qv[4], r = qv[5];
  const double dx = ref[1], dy = ref[2], dz = ref[3];
  const double dvx = ref[4], dvy = ref[5], dvz = ref[6];
  const double dax = ref[7], day = ref[8], daz = ref[9];
  const double yaw_d = ref[10];
  const double w1u[3] = {f->w1[0], f->w1[1], f->w1[2]};
  const double w2u[3] = {f->w2[0], f->w2[1], f->w2[2]};

  /* outer_loop */
  const double drag = f->drag_kt / f->mass;
  const double ax = dax + f->kd[0] * (dvx - vx) + f->kp[0] * (dx - px) + drag * vx;
  const double ay = day + f->kd[1] * (dvy - vy) + f->kp[1] * (dy - py) + drag * vy;
  const double az = daz + f->kd[2] * (dvz - vz) + f->kp[2] * (dz - pz) + drag * vz + f->gravity;
  const double c = cos(yaw_d), s = sin(yaw_d);
  const double norm = sqrt(ax * ax + ay * ay + az * az);
  double theta_d = atan2(ax * c + ay * s, az);
  double phi_d = asin(clip((ax * s - ay * c) / py_max(norm, 1e-12), -1.0, 1.0));
  if (f->tilt_limited) {
    const double lim = f->tilt_lim;
    phi_d = clip(phi_d, -lim, lim);
    theta_d = clip(theta_d, -lim, lim);
  }
  /* body z, thrust, attitude */
  const double bzx = 2.0 * (qx * qz + qw * qy), bzy = 2.0 * (qy * qz - qw * qx), bzz = 1.0 - 2.0 * (qx * qx + qy * qy);
  const double u = f->mass * (ax * bzx + ay * bzy + az * bzz);
  const double phi = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy));
  const double theta = asin(clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0));
  const double psi = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));

  /* link */
  const double ex[3] = {f->ang_x[0], f->ang_x[1], f->ang_x[2]};
  const double exd[3] = {f->ang_xd[0], f->ang_xd[1], f->ang_xd[2]};
  const double e0 = ex[0] - phi, e1 = ex[1] - theta;
  const double e2 = wrap_angle(ex[2] - psi);
  const double wa = exd[0] + f->k_eta[0] * e0, wb = exd[1] + f->k_eta[1] * e1, wc = exd[2] + f->k_eta[2] * e2;
  const double cf = cos(phi), sf = sin(phi), ct = cos(theta), st = sin(theta);
  const double raw[3] = {wa - st * wc, cf * wb + sf * ct * wc, -sf * wb + cf * ct * wc};
  const double nu_d[3] = {f->rate_x[0], f->rate_x[1], f->rate_x[2]};
  const double nu_dd[3] = {f->rate_xd[0], f->rate_xd[1], f->rate_xd[2]};

  /* Theorem 3.1, (25) */
  const double e[3] = {p - nu_d[0], q - nu_d[1], r - nu_d[2]};
  const double fr[3] = {q * r, p * r, p * q};
  double alpha_e[3], sv[3], tau[3];
  for (int i = 0; i < 3; i++) alpha_e[i] = f->alpha * e[i];
  for (int i = 0; i < 3; i++) sv[i] = alpha_e[i] + w1u[i] * fr[i] - nu_dd[i];
  for (int i = 0; i < 3; i++) tau[i] = -w2u[i] * sv[i];

  /* mixer.mix_components */
  double thrust[4];
  int saturated = 0;
  const double (*cc)[4] = f->inv_cols;
  if (!f->limited) {
    for (int i = 0; i < 4; i++) thrust[i] = cc[0][i] * u + cc[1][i] * tau[0] + cc[2][i] * tau[1] + cc[3][i] * tau[2];
  } else {
    const double f_min = f->f_min, f_max = f->f_max;
    const double u_c = clip(u, 4.0 * f_min, 4.0 * f_max);
    double base[4], d_rp[4], d_yaw[4];
    for (int i = 0; i < 4; i++) base[i] = u_c * cc[0][i];
    for (int i = 0; i < 4; i++) d_rp[i] = tau[0] * cc[1][i] + tau[1] * cc[2][i];
    const double k_rp = max_scale(base, d_rp, f_min, f_max);
    for (int i = 0; i < 4; i++) base[i] = base[i] + k_rp * d_rp[i];
    for (int i = 0; i < 4; i++) d_yaw[i] = tau[2] * cc[3][i];
    const double k_yaw = max_scale(base, d_yaw, f_min, f_max);
    for (int i = 0; i < 4; i++) thrust[i] = clip(base[i] + k_yaw * d_yaw[i], f_min, f_max);
    saturated = (u_c != u) || (k_rp < 1.0) || (k_yaw < 1.0);
  }

  /* the filters see this update's commands */
  const double eta_d[3] = {phi_d, theta_d, yaw_d};
  filter_advance(f->af, f->ang_x, f->ang_xd, eta_d);
  filter_advance(f->rf, f->rate_x, f->rate_xd, raw);

  /* write the rotor commands; the thrust now is the motor state, or the command without lag */
  double rotor_now[4];
  for (int i = 0; i < 4; i++) d->ctrl[f->rotor_ids[i]] = thrust[i];
  for (int i = 0; i < 4; i++) rotor_now[i] = (f->act_adr[i] >= 0) ? d->act[f->act_adr[i]] : d->ctrl[f->rotor_ids[i]];

  /* PaperLaw.update */
  if (!f->adapt) {
    f->adapting = 0;
  } else {
    const int adapting = f->pause_on_saturation ? !saturated : 1;
    f->adapting = adapting;
    if (adapting) {
      const double *n2d = f->corrected ? nu_dd : nu_d;
      double dw1[3], dw2[3], nw1[3], nw2[3];
      for (int i = 0; i < 3; i++) dw1[i] = f->g1 * fr[i] * e[i];
      for (int i = 0; i < 3; i++) dw2[i] = f->g2 * e[i] * (alpha_e[i] + w1u[i] * fr[i] - n2d[i]);
      for (int i = 0; i < 3; i++) nw2[i] = w2u[i] + f->dt * dw2[i];
      for (int i = 0; i < 3; i++) nw1[i] = w1u[i] + f->dt * dw1[i];
      if (f->projection) {
        const double b = f->w1_bound;
        for (int i = 0; i < 3; i++) nw1[i] = clip(nw1[i], -b, b);
        for (int i = 0; i < 3; i++) nw2[i] = clip(nw2[i], f->w2_min[i], f->w2_max[i]);
      }
      for (int i = 0; i < 3; i++) { f->w1[i] = nw1[i]; f->w2[i] = nw2[i]; }
    }
  }

  /* Recorder.record */
  const double rx = dx - px, ry = dy - py, rz = dz - pz;
  f->pos_err2 += rx * rx + ry * ry + rz * rz;
  f->rate_err2 += e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
  f->saturated += saturated;
  double top = rotor_now[0];
  for (int i = 1; i < 4; i++) top = py_max(top, rotor_now[i]);
  f->max_thrust = py_max(f->max_thrust, top);
  f->updates += 1;
  if (f->k % f->decimation == 0) {
    if (f->log_rows >= f->log_cap) { f->error = 3; return; }
    double *row = f->log + QA_LOG_WIDTH * f->log_rows;
    int n = 0;
#define PUT(x) (row[n++] = (x))
    PUT(t);
    PUT(px); PUT(py); PUT(pz);
    PUT(vx); PUT(vy); PUT(vz);
    PUT(qw); PUT(qx); PUT(qy); PUT(qz);
    PUT(phi); PUT(theta); PUT(psi);
    PUT(p); PUT(q); PUT(r);
    PUT(dx); PUT(dy); PUT(dz);
    PUT(dvx); PUT(dvy); PUT(dvz);
    PUT(dax); PUT(day); PUT(daz);
    PUT(phi_d); PUT(theta_d); PUT(yaw_d);
    PUT(ex[0]); PUT(ex[1]); PUT(ex[2]);
    PUT(nu_d[0]); PUT(nu_d[1]); PUT(nu_d[2]);
    PUT(nu_dd[0]); PUT(nu_dd[1]); PUT(nu_dd[2]);
    PUT(e[0]); PUT(e[1]); PUT(e[2]);
    PUT(u);
    PUT(tau[0]); PUT(tau[1]); PUT(tau[2]);
    for (int rr = 0; rr < 4; rr++)
      PUT(f->m_rows[rr][0] * thrust[0] + f->m_rows[rr][1] * thrust[1] + f->m_rows[rr][2] * thrust[2] + f->m_rows[rr][3] * thrust[3]);
    for (int i = 0; i < 4; i++) PUT(thrust[i]);
    for (int i = 0; i < 4; i++) PUT(rotor_now[i]);
    for (int i = 0; i < 3; i++) PUT(w1u[i]);
    for (int i = 0; i < 3; i++) PUT(w2u[i]);
    PUT((double)saturated);
    PUT((double)f->adapting);
    /* PaperLaw.log_values: the Lyapunov function (28) */
    double v = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    for (int i = 0; i < 3; i++) {
      const double d1 = w1u[i] - f->true_w1[i], d2 = w2u[i] - f->true_diag[i];
      v = v + d1 * d1 / (2 * f->g1) + d2 * d2 / (2 * f->g2 * f->true_diag[i]);
    }
    PUT(v);
#undef PUT
    f->log_rows += 1;
  }
}

void qa_mjcb_control(const mjModel *m, mjData *d) {
  qa_flight *f;
  if (g_mode == 1) {
    if (m->nuserdata < 1) return;
    const double idx = d->userdata[0];
    if (!(idx >= 0.0 && idx < (double)g_n)) return;
    f = &g_flights[(long long)idx];
  } else {
    f = g_flights;
    if (f == NULL || (long long)(size_t)d != f->data_addr) return;
  }
  const long long call = f->calls++;
  if (call % f->calls_per_period != 0) return;  /* not the first invocation of a period */
  if (f->stop_at >= 0 || f->error) return;
  const long long j = f->k - f->block_start;
  if (j < 0 || j >= f->block_len) { f->error = 1; return; }  /* more periods than the block */
  const double *ref = f->ref + QA_REF_WIDTH * j;
  if (d->time != ref[0]) { f->error = 2; return; }  /* the clock is not where Python sampled the reference */
  if (f->k > 0 && f->k != f->no_check_at && suspect(f, d, ref)) { f->stop_at = f->k; return; }
  update(f, d, ref);
  f->k += 1;
}
