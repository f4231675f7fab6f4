/* mjhop rigid contact: the paper's contact model (Sec. 2.2) for the stance, in C.
 *
 * The flight runs in the contact-free hopper on the stepping core of _core.c. Here: the impact
 * map (5)-(6) at the landed touchdown, the stance in the pinned twin (the tiptoe at (x_A, h))
 * with the stance law (15)-(17), the pin's reaction lambda (eq. 7), the lift-off where
 * lambda_z reaches zero (bisected on the step length), the friction cone |lambda_x| <=
 * mu lambda_z (a slip is a fall of its own kind) and the fall checks. The full model's data
 * holds the pinned state throughout the stance (sync), so that one hopper is observed.
 *
 * mjhop/sim/backends/pyrigid.py (PyRigid) is the readable spec: the same MuJoCo calls and the
 * same floating-point operations in the same order, so both give bit-identical trajectories
 * (tests/sim/test_rigid_core.py). The exported functions are PyRigid's methods with a
 * hop_rigid_ prefix. Compile with -ffp-contract=off, as _core.c.
 */
#include <math.h>
#include <mujoco/mujoco.h>

#include "_core_layout.h"

int hop_flagged(const mjModel* m, const mjData* d);
int hop_unhealthy(const mjModel* m, const mjData* d, const hop_const* c);

/* The twin's body whose interaction force with the world is the pin's reaction: the foot. */
#define FOOT 1

/* The full model's data at the pinned state: q = [x_A, h, q_twin], qdot = [0, 0, qdot_twin],
 * the twin's time and controls, and the kinematics. */
void hop_rigid_sync(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                    const hop_rigid* r) {
  const mjModel* tm = r->m;
  const mjData* td = r->d;
  d->qpos[0] = r->x_A;
  d->qpos[1] = c->ground;
  for (int j = 0; j < tm->nq; j++) d->qpos[2 + j] = td->qpos[j];
  d->qvel[0] = 0.0;
  d->qvel[1] = 0.0;
  for (int j = 0; j < tm->nv; j++) d->qvel[2 + j] = td->qvel[j];
  for (int j = 0; j < m->nu; j++) d->ctrl[j] = td->ctrl[j];
  d->time = td->time;
  mj_kinematics(m, d);
  s->t_step = d->time;
}

/* The potential energy M g h of the pin's height h (the twin's energy is measured from the
 * pin, the full model's from z = 0). */
static double lift(const mjModel* m, const hop_const* c) {
  return -c->mass * m->opt.gravity[2] * c->ground;
}

/* The stance law (15)-(17) on the twin (q = [th1, th12, th23, th_r]), if on, plus the extra
 * torques (after mj_step1: the energy). */
static void torques(mjData* td, const hop_const* c, const hop_state* s, double h_pot) {
  if (!c->law_enabled) {
    for (int j = 0; j < 3; j++) td->ctrl[j] = s->extra[j];
    return;
  }
  const double *qpos = td->qpos, *qvel = td->qvel;
  double E = td->energy[0] + td->energy[1] + h_pot;
  double e = c->P_E * (E - c->E0);
  double th12 = qpos[1], th23 = qpos[2];
  double M_B = e * (th12 > 0 ? 1.0 : (th12 < 0 ? -1.0 : 0.0));
  double M_C = e * (th23 > 0 ? 1.0 : (th23 < 0 ? -1.0 : 0.0));
  double M_D = -c->P_r * qpos[3] - c->D_r * qvel[3];
  td->ctrl[0] = M_B + s->extra[0];
  td->ctrl[1] = M_C + s->extra[1];
  td->ctrl[2] = M_D + s->extra[2];
}

/* mj_step1, the stance torques, mj_step2 in the twin, with step length h. */
static void twin_step(mjModel* tm, mjData* td, const hop_const* c, const hop_state* s,
                      double h_pot, double h) {
  tm->opt.timestep = h;
  mj_step1(tm, td);
  torques(td, c, s, h_pot);
  mj_step2(tm, td);
  tm->opt.timestep = c->dt;
}

/* (lambda_x, lambda_z) of the pin at the current state with the stance torques there (eq. 9):
 * the stages of mj_forward (sensors aside) around the torques, so that the data then holds the
 * forward dynamics of the step that follows. */
static void reaction(const mjModel* tm, mjData* td, const hop_const* c, const hop_state* s,
                     double h_pot, double out[2]) {
  mj_step1(tm, td);
  torques(td, c, s, h_pot);
  mj_forwardSkip(tm, td, mjSTAGE_VEL, 1);
  mj_rnePostConstraint(tm, td);
  out[0] = td->cfrc_int[6 * FOOT + 3];
  out[1] = td->cfrc_int[6 * FOOT + 5];
}

/* F2G: the impact map (5)-(6) at the landed touchdown, qdot+ = qdot- + H^-1 G^T Lambda with
 * Lambda = -(G H^-1 G^T)^-1 G qdot- and G = [I_2 0] (the slides are the tiptoe), into the
 * twin; TOUCHDOWN, or SLIP if the impulse leaves the friction cone. */
int hop_rigid_impact(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                     hop_rigid* r) {
  mjModel* tm = r->m;
  mjData* td = r->d;
  int nv = m->nv;
  mjtNum y[2 * 64] = {0}, x[2 * 64], qdot[64];
  if (nv > 64) return UNSTABLE;
  mj_forward(m, d);
  y[0] = 1.0;
  y[nv + 1] = 1.0;
  mj_solveM(m, d, x, y, 2);
  double A00 = x[0], A10 = x[1], A01 = x[nv], A11 = x[nv + 1];
  double det = A00 * A11 - A01 * A10;
  double v0 = d->qvel[0], v1 = d->qvel[1];
  double L_x = -(A11 * v0 - A01 * v1) / det;
  double L_z = -(A00 * v1 - A10 * v0) / det;
  for (int i = 0; i < nv; i++) qdot[i] = d->qvel[i] + x[i] * L_x + x[nv + i] * L_z;
  r->x_A = d->qpos[0];
  mj_resetData(tm, td);
  for (int j = 0; j < tm->nq; j++) td->qpos[j] = d->qpos[2 + j];
  for (int j = 0; j < tm->nv; j++) td->qvel[j] = qdot[2 + j];
  td->time = d->time;
  r->lambda_z_peak = 0.0;
  r->k = 0;
  r->lambda_x = L_x;
  r->lambda_z = L_z;
  r->required_friction = L_z > 0.0 ? fabs(L_x) / L_z : INFINITY;
  hop_rigid_sync(m, d, c, s, r);
  if (!(fabs(L_x) <= r->friction * L_z)) {
    r->halt = HALT_IMPACT_SLIP;
    return SLIP;
  }
  return TOUCHDOWN;
}

/* Whether the loaded stance force is outside the friction cone (the peak and the requirement
 * so far updated). */
static int slipped(hop_rigid* r, const double lam[2]) {
  if (lam[1] > r->lambda_z_peak) r->lambda_z_peak = lam[1];
  if (lam[1] < r->load_fraction * r->lambda_z_peak) return 0;
  double ratio = fabs(lam[0]) / lam[1];
  if (ratio > r->required_friction) r->required_friction = ratio;
  return ratio > r->friction;
}

/* Does the periodic check need a look at the full model: a hinge faster than omega_max, B, C
 * or D below the pin, D less than hip_min above it (on the twin, after its mj_step1)? */
static int needs_look(const mjData* td, const hop_const* c, const hop_rigid* r) {
  const double *v = td->qvel, *x = td->site_xpos;
  for (int j = 0; j < 4; j++)
    if (fabs(v[j]) > c->omega_max) return 1;
  double zB = x[3 * r->site_B + 2], zC = x[3 * r->site_C + 2], zD = x[3 * r->site_D + 2];
  return zB < 0.0 || zC < 0.0 || zD < 0.0 || zD < c->hip_min;
}

/* G2F (eq. 7): bisect the last step's length on lambda_z > 0, land on the lift-off, and put
 * x_G = x_A + the twin's CoM there (then the full model's mj_forward). */
static int land_liftoff(mjModel* m, mjData* d, const hop_const* c, hop_state* s, hop_rigid* r,
                        double h_pot) {
  mjModel* tm = r->m;
  mjData* td = r->d;
  double lam[2];
  double lo = 0.0, hi = c->dt;
  for (int k = 0; k < c->bisections; k++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    mj_setState(tm, td, r->start, c->spec);
    twin_step(tm, td, c, s, h_pot, mid);
    reaction(tm, td, c, s, h_pot, lam);
    if (lam[1] > 0.0)
      lo = mid;
    else
      hi = mid;
  }
  mj_setState(tm, td, r->start, c->spec);
  twin_step(tm, td, c, s, h_pot, hi);
  if (!isfinite(td->time)) {
    r->halt = HALT_NONFINITE_TIME;
    return UNSTABLE;
  }
  mj_kinematics(tm, td);
  mj_comPos(tm, td);
  r->x_G = r->x_A + td->subtree_com[3 * FOOT];
  hop_rigid_sync(m, d, c, s, r);
  mj_forward(m, d);
  return STRIDE;
}

/* Pinned stance steps until t_stop, max_steps, a lift-off (landed: STRIDE, x_G in r), a slip
 * (SLIP), an instability (UNSTABLE) or a fall to name (HEALTH: the full model's data at the
 * state is unhealthy); the fall checks every check_every stance steps since the touchdown and
 * at the end. The first step of a call is a full one (mj_step1, the law, mj_step2); the
 * others integrate the forward dynamics the last reaction computed (mj_Euler), which a full
 * step would recompute bit for bit. */
int hop_rigid_stance(mjModel* m, mjData* d, const hop_const* c, hop_state* s, hop_rigid* r,
                     double t_stop, long max_steps) {
  mjModel* tm = r->m;
  mjData* td = r->d;
  double h_pot = lift(m, c), lam[2];
  int forward_done = 0;
  for (long k = 0; k < max_steps; k++) {
    if (td->time >= t_stop) break;
    mj_getState(tm, td, r->start, c->spec);
    if (forward_done)
      mj_Euler(tm, td);
    else
      twin_step(tm, td, c, s, h_pot, c->dt);
    const double* v = td->qvel;
    if (!isfinite(v[0] + v[1] + v[2] + v[3])) {
      r->halt = HALT_NONFINITE;
      return UNSTABLE;
    }
    reaction(tm, td, c, s, h_pot, lam);
    forward_done = 1;
    r->k++;
    if (lam[1] <= 0.0) {
      if (hop_flagged(tm, td)) {
        r->halt = HALT_WARNING;
        return UNSTABLE;
      }
      return land_liftoff(m, d, c, s, r, h_pot);
    }
    if (slipped(r, lam)) {
      r->lambda_x = lam[0];
      r->lambda_z = lam[1];
      hop_rigid_sync(m, d, c, s, r);
      r->halt = HALT_STANCE_SLIP;
      return SLIP;
    }
    if (r->k % r->check_every == 0 && needs_look(td, c, r)) {
      if (hop_flagged(tm, td)) {
        r->halt = HALT_WARNING;
        return UNSTABLE;
      }
      hop_rigid_sync(m, d, c, s, r);
      if (hop_unhealthy(m, d, c)) return HEALTH;
    }
  }
  if (hop_flagged(tm, td)) {
    r->halt = HALT_WARNING;
    return UNSTABLE;
  }
  hop_rigid_sync(m, d, c, s, r);
  return hop_unhealthy(m, d, c) ? HEALTH : RUNNING;
}
