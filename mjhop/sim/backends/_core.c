/* mjhop stepping core: the per-step loop of the simulator in C.
 *
 * It runs the same steps as the Python backend, mjhop/sim/backends/pycore.py (the readable spec:
 * PyCore.flight_step, stance_step, track_stance, liftoff_ahead, unhealthy, sample_due), with
 * the same floating-point operations in the same order, and returns to Python at every event,
 * which mjhop/sim/landing.py then locates (touchdown landing, lift-off bisection, stride
 * records; the touchdown and lift-off steps themselves are landed here, hop_land_*). The
 * exported functions are the methods of mjhop.sim.backends.core.Core with a hop_ prefix
 * (and hop_sizeof, the layout check). tests/test_sim_parity.py checks that both backends give
 * bit-identical trajectories.
 *
 * Compile with -ffp-contract=off: a fused multiply-add would change the last bit.
 */
#include <math.h>
#include <mujoco/mujoco.h>

/* hop_const, hop_state, hop_sampler and the stepping codes (RUNNING, TOUCHDOWN, ...): written
 * from their one declaration, the ctypes structures of mjhop/sim/backends/layout.py, at build time. */
#include "_core_layout.h"

/* sizeof of the structs in the order of mjhop.sim.backends.layout.STRUCTS (checked at load). */
long hop_sizeof(int which) {
  switch (which) {
    case 0: return sizeof(hop_const);
    case 1: return sizeof(hop_state);
    case 2: return sizeof(hop_sampler);
    case 3: return sizeof(hop_member);
    case 4: return sizeof(hop_rigid);
    default: return -1;
  }
}

static double sgn(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0); }

/* x_G, xdot_G, z_G, zdot_G, Pi_A (mjhop.quantities; eq. 14). */
static void com(const mjModel* m, mjData* d, const hop_const* c, double out[5]) {
  mj_subtreeVel(m, d);
  const double* r = d->subtree_com + 3 * c->root;
  const double* v = d->subtree_linvel + 3 * c->root;
  double L_Gy = d->subtree_angmom[3 * c->root + 1];
  double M = c->mass;
  double dx = r[0] - d->qpos[0], dz = r[2] - d->qpos[1];
  double p_x = M * v[0], p_z = M * v[2];
  out[0] = r[0];
  out[1] = v[0];
  out[2] = r[2];
  out[3] = v[2];
  out[4] = L_Gy + dz * p_x - dx * p_z;
}

/* Flight torques, eqs. (11)-(14), plus the external offset. */
static void flight(mjData* d, const hop_const* c, const hop_state* s, const double cm[5]) {
  const double *qpos = d->qpos, *qvel = d->qvel;
  double M_B = 0, M_C = 0, M_D = 0;
  if (c->law_enabled) {
    double x_Delta = c->P_Pi * cm[4] - s->K_v;
    M_B = -c->D_B * qvel[3];
    M_C = -c->D_C * qvel[4];
    M_D = c->P * (qpos[0] - (cm[0] + x_Delta)) + c->D * (qvel[0] - cm[1]);
  }
  d->ctrl[0] = M_B + s->extra[0];
  d->ctrl[1] = M_C + s->extra[1];
  d->ctrl[2] = M_D + s->extra[2];
}

/* Stance torques, eqs. (15)-(17), plus the external offset. */
static void stance(mjData* d, const hop_const* c, const hop_state* s) {
  const double *qpos = d->qpos, *qvel = d->qvel;
  double M_B = 0, M_C = 0, M_D = 0;
  if (c->law_enabled) {
    double E = d->energy[0] + d->energy[1];
    double e = c->P_E * (E - c->E0);
    M_B = e * sgn(qpos[3]);
    M_C = e * sgn(qpos[4]);
    M_D = -c->P_r * qpos[5] - c->D_r * qvel[5];
  }
  d->ctrl[0] = M_B + s->extra[0];
  d->ctrl[1] = M_C + s->extra[1];
  d->ctrl[2] = M_D + s->extra[2];
}

/* The law of the current phase at the current state (after mj_step1). */
void hop_torques(const mjModel* m, mjData* d, const hop_const* c, const hop_state* s) {
  if (s->phase == 1) {
    stance(d, c, s);
  } else {
    double cm[5];
    com(m, d, c, cm);
    flight(d, c, s, cm);
  }
}

/* One controlled step: mj_step1, the law, mj_step2. */
void hop_controlled_step(const mjModel* m, mjData* d, const hop_const* c, const hop_state* s) {
  mj_step1(m, d);
  hop_torques(m, d, c, s);
  mj_step2(m, d);
}

/* n controlled steps in a row (no event tests, no landing): the core's own cost of a step,
 * which bench/bench_rl_env.py measures the physics limit with. */
void hop_controlled_steps(const mjModel* m, mjData* d, const hop_const* c, const hop_state* s,
                          long n) {
  for (long k = 0; k < n; k++) hop_controlled_step(m, d, c, s);
}

/* The torque motor j applied in the step that ended here: its control within the torque
 * limits (ctrlrange), as mj_fwdActuation clamps it. (d->actuator_force is not used: the
 * lift-off look-ahead overwrites it with the next step's.) */
static double applied(const mjModel* m, const mjData* d, int j) {
  double u = d->ctrl[j];
  if (!m->actuator_ctrllimited[j]) return u;
  return mju_clip(u, m->actuator_ctrlrange[2 * j], m->actuator_ctrlrange[2 * j + 1]);
}

/* A state sampler on the time grid t0 + k / rate (k = 0, 1, ...): the grid time t_k is sampled
 * at the end of the first step that ends at or after due = t_k - half (half = dt/2 unless set).
 * A row is [time, qpos, qvel, applied torques, K_v, phase, x_G, xdot_G, Pi_A, E]. Inside the
 * stepping loop the derived quantities of a row are taken from the next step's mj_step1, which
 * computes the same stages at the same state (the row is `pending` until then); a row still
 * pending when the loop returns, or one taken from Python, gets them from the separate data
 * `probe`, so that sampling never perturbs the simulation. The struct is
 * mjhop.sim.backends.layout.HopSampler. */

/* Append the direct part of a row (time, q, qdot, torques, K_v, phase) and move to the next
 * grid time still ahead. */
static void take_row(hop_sampler* g) {
  const mjModel* m = g->m;
  const mjData* d = g->d;
  const hop_state* s = g->s;
  double* row = (double*)g->rows + (long)g->row_len * g->n_rows;
  int i = 0;
  row[i++] = d->time;
  for (int j = 0; j < m->nq; j++) row[i++] = d->qpos[j];
  for (int j = 0; j < m->nv; j++) row[i++] = d->qvel[j];
  for (int j = 0; j < m->nu; j++) row[i++] = applied(m, d, j);
  row[i++] = s->K_v;
  row[i++] = s->phase;
  g->n_rows++;
  g->k_prev = g->k;
  g->due_prev = g->due;
  long k = g->k + 1;
  while (g->t0 + (double)k / g->rate - g->half <= d->time) k++;
  g->k = k;
  g->due = g->t0 + (double)k / g->rate - g->half;
}

/* The derived part of the last row (x_G, xdot_G, Pi_A, E) from the data p, whose position and
 * velocity stages and subtree velocities were computed at the row's state. */
static void derive_row(hop_sampler* g, const mjData* p) {
  const mjModel* m = g->m;
  const hop_const* c = g->c;
  double* last = (double*)g->rows + (long)g->row_len * (g->n_rows - 1);
  double* row = last + 1 + m->nq + m->nv + m->nu + 2; /* after time, q, qdot, torques, K_v, phase */
  int r = c->root;
  double x_G = p->subtree_com[3 * r], z_G = p->subtree_com[3 * r + 2];
  double xdot_G = p->subtree_linvel[3 * r], zdot_G = p->subtree_linvel[3 * r + 2];
  double M = c->mass;
  double dx = x_G - p->qpos[0], dz = z_G - p->qpos[1];
  row[0] = x_G;
  row[1] = xdot_G;
  row[2] = p->subtree_angmom[3 * r + 1] + dz * (M * xdot_G) - dx * (M * zdot_G);
  row[3] = p->energy[0] + p->energy[1];
  g->pending = 0;
}

/* The derived part of the last row computed on the probe (the stages of mj_forward they need,
 * Sampler.STAGES), so that the simulation's own data is not touched. */
static void derive_on_probe(hop_sampler* g) {
  const mjModel* m = g->m;
  const mjData* d = g->d;
  mjData* p = g->probe;
  mju_copy(p->qpos, d->qpos, m->nq);
  mju_copy(p->qvel, d->qvel, m->nv);
  mj_kinematics(m, p);
  mj_comPos(m, p);
  mj_energyPos(m, p);
  mj_crb(m, p);
  mj_comVel(m, p);
  mj_energyVel(m, p);
  mj_subtreeVel(m, p);
  derive_row(g, p);
}

/* Append a row if the current time is due (and there is room), complete. Mirrored by
 * PyCore.sample_due. */
void hop_sample_due(hop_sampler* g) {
  const mjData* d = g->d;
  if (d->time < g->due || g->n_rows >= g->cap) return;
  take_row(g);
  derive_on_probe(g);
}

/* A lift-off seen by the stance step that started at time t lies in the step before: a row
 * taken at t lay past it, so it is taken back, and its grid time with it (one row at most:
 * every step tests its start state). */
static void retract_row_at(hop_sampler* g, double t) {
  const double* rows = g->rows;
  if (g->n_rows == 0 || rows[(long)g->row_len * (g->n_rows - 1)] != t) return;
  g->n_rows--;
  g->pending = 0;
  g->k = g->k_prev;
  g->due = g->due_prev;
}

static int flight_step(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                       double* bufs, int n, hop_sampler* g) {
  double* cur = bufs + n * s->flip;
  double cm[5];
  if (s->armed) mj_getState(m, d, cur, c->spec);
  mj_step1(m, d);
  com(m, d, c, cm);
  if (g && g->pending) derive_row(g, d);
  flight(d, c, s, cm);
  double z_A = d->qpos[1];
  if (z_A > s->toe_apex) s->toe_apex = z_A;
  if (cm[2] > s->com_apex) s->com_apex = cm[2];
  if (!s->armed && z_A > c->ground && cm[3] <= 0.0) {
    s->armed = 1;
    mj_getState(m, d, cur, c->spec);
  }
  mj_step2(m, d);
  return (s->armed && d->qpos[1] < c->ground) ? TOUCHDOWN : RUNNING;
}

static void track_stance(const mjData* d, const hop_const* c, hop_state* s, double* ring_t,
                         double* ring_s) {
  double t = d->time, z_A = d->qpos[1], zdot_A = d->qvel[1];
  if (t - s->t_touchdown <= c->rebound_window && zdot_A > s->rebound) s->rebound = zdot_A;
  if (c->ground - z_A > s->penetration) s->penetration = c->ground - z_A;
  double rolling = c->tip_radius * (d->qpos[2] - s->th1_td);
  double slip = fabs(d->qpos[0] - s->x_A_td + rolling);
  /* Samples older than the margin can no longer be within it of the lift-off. */
  while (s->ring_len > 0 && ring_t[s->ring_head] <= t - c->slip_end_margin) {
    if (ring_s[s->ring_head] > s->slip_old_max) s->slip_old_max = ring_s[s->ring_head];
    s->ring_head = (s->ring_head + 1) % c->ring_cap;
    s->ring_len--;
  }
  if (s->ring_len < c->ring_cap) {
    int tail = (s->ring_head + s->ring_len) % c->ring_cap;
    ring_t[tail] = t;
    ring_s[tail] = slip;
    s->ring_len++;
  }
}

static double normal_force(const mjData* d) { return d->nefc > 0 ? d->efc_force[0] : 0.0; }

/* The vertical ground force -lambda_z of eq. (9): what a rigid, pinned tiptoe would need at the
 * state of the last mj_fwdAcceleration. With the constraint Jacobian G = [I_2 0] (the tiptoe is
 * the origin of the slides), lambda = (G H^-1 G^T)^-1 G qacc_smooth. */
double hop_rigid_normal_force(const mjModel* m, mjData* d) {
  int nv = m->nv;
  mjtNum y[2 * 64] = {0}, x[2 * 64];
  if (nv > 64) return NAN;
  y[0] = 1.0;
  y[nv + 1] = 1.0;
  mj_solveM(m, d, x, y, 2);
  double A00 = x[0], A10 = x[1], A01 = x[nv], A11 = x[nv + 1];
  double det = A00 * A11 - A01 * A10;
  double lambda_z = (-A10 * d->qacc_smooth[0] + A00 * d->qacc_smooth[1]) / det;
  return -lambda_z;
}

static int stance_step(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                       double* bufs, int n, double* ring_t, double* ring_s, hop_sampler* g) {
  int guarded = d->time - s->t_touchdown < c->liftoff_guard;
  s->flip ^= 1;
  mj_getState(m, d, bufs + n * s->flip, c->spec);
  mj_step1(m, d);
  if (g && g->pending) {
    mj_subtreeVel(m, d);
    derive_row(g, d);
  }
  hop_torques(m, d, c, s);
  mj_step2(m, d);
  /* the force is that at the step's start: the lift-off lies in the previous step, or, when
   * the caller has just changed the torques (which makes the force jump), at that start */
  if (!guarded && hop_rigid_normal_force(m, d) <= 0.0)
    return s->controls_changed ? LIFTOFF_HERE : LIFTOFF;
  track_stance(d, c, s, ring_t, ring_s);
  /* The tiptoe clearly off the ground in the stance phase (thrown up off the nominal gait):
   * the stance ends here, as it does after an airborne time of max_airborne. */
  if (d->qpos[1] > c->ground + c->airborne_height) return AIRBORNE;
  /* A split stance: the soft contact lets go while the rigid contact would still push. */
  if (normal_force(d) > 0.0) {
    s->soft_lost = 0;
  } else if (!s->soft_lost) {
    s->soft_lost = 1;
    s->t_soft_lost = d->time;
    if (!guarded) { /* in the guard window it is the first contact step's bounce */
      s->n_split++;
      return SPLIT;
    }
  } else if (d->time - s->t_soft_lost > c->max_airborne) {
    return AIRBORNE; /* off the ground too long for a split stance: a lift-off after all */
  }
  return RUNNING;
}

/* The eq. (9) force at the current state with the stance torques there: the first half of a
 * stance step (mj_step1, the law, the smooth acceleration). */
double hop_force_here(const mjModel* m, mjData* d, const hop_const* c, const hop_state* s) {
  mj_step1(m, d);
  hop_torques(m, d, c, s);
  mj_fwdActuation(m, d);
  mj_fwdAcceleration(m, d);
  return hop_rigid_normal_force(m, d);
}

/* The lift-off test of the next stance step, made now: is the current state already past a
 * lift-off? The test (mj_step1, the stance law, the eq. (9) force) is the first half of that
 * step, which repeats it bit for bit. It runs where the loop stops (the state returned to
 * Python, which may also be the last row the sampler has room for), so that nobody sees a
 * state that the lift-off landing then takes back (other rows: retract_row_at).
 * Past a lift-off the current state becomes the start of the step that was not taken, as that
 * step would have made it, and Python lands the lift-off in the previous step; otherwise the
 * state is restored (the controls too). Mirrored by PyCore.liftoff_ahead. */
static int liftoff_ahead(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                         double* bufs, int n) {
  if (s->phase != 1 || d->time - s->t_touchdown < c->liftoff_guard) return RUNNING;
  double* next = bufs + n * (1 - s->flip);
  mj_getState(m, d, next, c->spec);
  if (hop_force_here(m, d, c, s) > 0.0) {
    mj_setState(m, d, next, c->spec);
    return RUNNING;
  }
  s->flip ^= 1;
  s->n_steps++; /* the step that saw the lift-off, as stance_step counts it */
  return LIFTOFF;
}

/* Did MuJoCo flag an instability (a warning), or is the state not finite? */
static int flagged(const mjModel* m, const mjData* d) {
  for (int i = 0; i < mjNWARNING; i++)
    if (d->warning[i].number) return 1;
  for (int i = 0; i < m->nq; i++)
    if (!isfinite(d->qpos[i])) return 1;
  for (int i = 0; i < m->nv; i++)
    if (!isfinite(d->qvel[i])) return 1;
  return 0;
}

/* flagged, exported (the fleet's check after an event landing). */
int hop_flagged(const mjModel* m, const mjData* d) { return flagged(m, d); }

/* Does the periodic check (instability, fall, runaway joint) need Python's attention? */
static int unhealthy(const mjModel* m, const mjData* d, const hop_const* c) {
  if (flagged(m, d)) return 1;
  for (int i = 2; i < m->nv; i++) /* the hinges th1, th12, th23, th_r */
    if (fabs(d->qvel[i]) > c->omega_max) return 1;
  int sites[3] = {c->site_B, c->site_C, c->site_D};
  for (int k = 0; k < 3; k++)
    if (d->site_xpos[3 * sites[k] + 2] < c->ground) return 1;
  return d->site_xpos[3 * c->site_D + 2] < c->ground + c->hip_min;
}

/* unhealthy, exported (the rigid stance's fall checks on the full model, _rigid.c). */
int hop_unhealthy(const mjModel* m, const mjData* d, const hop_const* c) {
  return unhealthy(m, d, c);
}

/* Step until time >= t_stop, max_steps steps, or an event; return the stepping code. With the
 * sampler g (or NULL) it samples after every step that ends on the grid without an event, and
 * stops (RUNNING, before t_stop) before a step when g is full. A row is final
 * once the next step has passed its lift-off test; the state the loop stops at is tested at
 * once (liftoff_ahead), so neither a returned state nor a row handed out lies past a lift-off
 * (this costs a half step per return, nothing per row). */
static int advance(const mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs,
                   double* ring_t, double* ring_s, double t_stop, long max_steps,
                   hop_sampler* g) {
  int n = mj_stateSize(m, c->spec);
  for (long k = 0; k < max_steps && d->time < t_stop; k++) {
    if (g && g->n_rows >= g->cap) break;
    /* MuJoCo resets the data (time included) on an instability: stop at once, and keep the
     * time before the reset for the error message. */
    if (d->time < s->t_step) return HEALTH;
    s->t_step = d->time;
    int event = s->phase == 1 ? stance_step(m, d, c, s, bufs, n, ring_t, ring_s, g)
                              : flight_step(m, d, c, s, bufs, n, g);
    s->n_steps++;
    s->controls_changed = 0;
    if (event == LIFTOFF) {
      if (g) retract_row_at(g, s->t_step);
      return event;
    }
    /* a split stance or the airborne fallback hands out its state: past a lift-off, it was
     * none (the rigid force reached zero first), and the lift-off is landed instead */
    if (event == SPLIT || event == AIRBORNE) {
      if (liftoff_ahead(m, d, c, s, bufs, n) != LIFTOFF) return event;
      if (event == SPLIT) s->n_split--;
      return LIFTOFF;
    }
    if (event != RUNNING) return event;
    if (s->n_steps % c->check_every == 0 && unhealthy(m, d, c)) return HEALTH;
    int sampling = g && d->time >= g->due && g->n_rows < g->cap;
    int fills = sampling && g->n_rows + 1 >= g->cap;
    int stopping = d->time >= t_stop || k + 1 >= max_steps || fills;
    if (stopping && liftoff_ahead(m, d, c, s, bufs, n) == LIFTOFF) return LIFTOFF;
    if (sampling) {
      take_row(g);
      g->pending = 1;
    }
  }
  /* the state handed back is checked for an instability whatever the step count (the fall
   * checks keep their grid, so that how a caller slices the run cannot move a fall) */
  return flagged(m, d) ? HEALTH : RUNNING;
}

/* Step until time >= t_stop, max_steps steps, or an event (advance); the last row, if still
 * pending, is completed on the probe. */
int hop_advance(const mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs,
                double* ring_t, double* ring_s, double t_stop, long max_steps, hop_sampler* g) {
  int code = advance(m, d, c, s, bufs, ring_t, ring_s, t_stop, max_steps, g);
  if (g && g->pending) derive_on_probe(g);
  return code;
}

/* ---------------------------------------------------------------- event landing
 * The touchdown and lift-off steps shortened onto the events, mirrored by PyCore.land_touchdown
 * and PyCore.land_liftoff (mjhop.sim.landing calls them; the stride is closed there). */

/* A controlled step of length h (the model's time step restored to c->dt after it). */
static void step_of(mjModel* m, mjData* d, const hop_const* c, const hop_state* s, double h) {
  m->opt.timestep = h;
  hop_controlled_step(m, d, c, s);
  m->opt.timestep = c->dt;
}

/* F2G (eq. 4): shorten the step that crossed the ground z_A = h to end at z_A = h + the
 * touchdown target (Euler: z(h) = z0 + h (v0 + h a), the root in (0, dt]), then start the
 * stance: phase, arming, the stance trackers. */
void hop_land_touchdown(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs) {
  double target = c->ground + c->touchdown_target;
  if (d->qpos[1] < target) {
    double a = d->qacc[1];
    mj_setState(m, d, bufs + mj_stateSize(m, c->spec) * s->flip, c->spec);
    double z0 = d->qpos[1], v0 = d->qvel[1];
    double cc = z0 - target;
    double disc = v0 * v0 - 4.0 * a * cc;
    double h = 2.0 * cc / (-v0 + sqrt(0.0 > disc ? 0.0 : disc));
    h = 0.0 > h ? 0.0 : h;
    step_of(m, d, c, s, c->dt < h ? c->dt : h);
  }
  s->phase = 1;
  s->armed = 0;
  s->soft_lost = 0;
  s->t_touchdown = d->time;
  s->x_A_td = d->qpos[0];
  s->th1_td = d->qpos[2];
  s->rebound = 0.0;
  s->penetration = 0.0;
  s->slip_old_max = 0.0;
  s->ring_head = s->ring_len = 0;
}

/* G2F (eq. 7): bisect the previous step's length on "eq. (9) force > 0" (c->bisections
 * halvings at most) and land on the lift-off. */
void hop_land_liftoff(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs) {
  int n = mj_stateSize(m, c->spec);
  double start[n];
  mju_copy(start, bufs + n * (1 - s->flip), n);
  double lo = 0.0, hi = c->dt;
  for (int k = 0; k < c->bisections; k++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    mj_setState(m, d, start, c->spec);
    step_of(m, d, c, s, mid);
    if (hop_force_here(m, d, c, s) > 0.0)
      lo = mid;
    else
      hi = mid;
  }
  mj_setState(m, d, start, c->spec);
  step_of(m, d, c, s, hi);
}

/* A lift-off at the start of the step just taken (LIFTOFF_HERE): back to that start. */
void hop_land_here(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs) {
  mj_setState(m, d, bufs + mj_stateSize(m, c->spec) * s->flip, c->spec);
}
