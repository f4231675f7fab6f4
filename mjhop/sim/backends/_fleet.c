/* mjhop fleet: one env step of N hoppers in one call, across threads (the GIL is released by
 * ctypes while it runs).
 *
 * Each member (hop_member, declared in mjhop/sim/backends/layout.py) is one simulator's
 * workspace. A call runs every member to its pause time as Simulator.advance does (the per-step
 * loop of _core.c, the touchdown and split-stance events landed here, the lift-off bisected
 * here), and hands a member back to Python at what only Python does: the stride to close at a
 * lift-off (K_v update, eq. 22, the stride feedback, the task's hooks), a fall or an
 * instability, the event budget. Members are independent (each has its own model and data), so
 * the results do not depend on the number of threads or on which thread runs which member.
 * MuJoCo's warnings go to the member whose step raised them (a thread-local handler), never to
 * stdout or MUJOCO_LOG.TXT.
 *
 * The contact field selects the contact model a member steps with: 0, MuJoCo's soft contact;
 * 1, the paper's rigid one (the flight on the core, the impact and the pinned stance of
 * _rigid.c on the member's hop_rigid), which hands a member back at the same points and at a
 * slip (SLIP) or an unstable stance (UNSTABLE).
 *
 * Compile with -ffp-contract=off, as _core.c.
 */
#include <pthread.h>
#include <stdint.h>
#include <string.h>
#include <mujoco/mujoco.h>

#include "_core_layout.h"

/* The exported functions of _core.c used here. */
int hop_advance(const mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs,
                double* ring_t, double* ring_s, double t_stop, long max_steps, void* g);
void hop_land_touchdown(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs);
void hop_land_liftoff(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs);
void hop_land_here(mjModel* m, mjData* d, const hop_const* c, hop_state* s, double* bufs);
int hop_flagged(const mjModel* m, const mjData* d);
int hop_rigid_impact(const mjModel* m, mjData* d, const hop_const* c, hop_state* s,
                     hop_rigid* r);
int hop_rigid_stance(mjModel* m, mjData* d, const hop_const* c, hop_state* s, hop_rigid* r,
                     double t_stop, long max_steps);

#define MAX_THREADS 256

static __thread hop_member* current;

static void on_warning(const char* msg) {
  if (!current) return;
  strncpy(current->warning, msg, sizeof(current->warning) - 1);
  current->warning[sizeof(current->warning) - 1] = 0;
  current->warned = 1;
}

/* The state at the stop: q, qdot, phase, K_v, time; x_G, xdot_G, z_G and the hip D's height
 * on the scratch data (mjhop.kinematics.Kinematics.motion: the stages in its order). */
static void observe(hop_member* e) {
  const mjModel* m = e->m;
  const mjData* d = e->d;
  const hop_const* c = e->c;
  const hop_state* s = e->s;
  mjData* p = e->scratch;
  double* io = e->io;
  int r = c->root;
  mju_copy(io + IO_QPOS, d->qpos, 6);
  mju_copy(io + IO_QVEL, d->qvel, 6);
  io[IO_PHASE] = s->phase;
  io[IO_K_V] = s->K_v;
  io[IO_TIME] = d->time;
  mju_copy(p->qvel, d->qvel, m->nv);
  mju_copy(p->qpos, d->qpos, m->nq);
  mj_kinematics(m, p);
  mj_comPos(m, p);
  mj_comVel(m, p);
  mj_subtreeVel(m, p);
  io[IO_X_G] = p->subtree_com[3 * r];
  io[IO_Z_G] = p->subtree_com[3 * r + 2];
  io[IO_XDOT_G] = p->subtree_linvel[3 * r];
  io[IO_HIP_Z] = p->site_xpos[3 * c->site_D + 2];
}

/* The action times its torque scale as the extra torques (SimSettings.extra_torque: a change
 * marks the controls changed). */
static void apply_action(hop_member* e) {
  hop_state* s = e->s;
  double* io = e->io;
  double x[3];
  for (int j = 0; j < 3; j++) x[j] = io[IO_ACTION + j] * io[IO_SCALE + j];
  if (x[0] != s->extra[0] || x[1] != s->extra[1] || x[2] != s->extra[2]) {
    for (int j = 0; j < 3; j++) s->extra[j] = x[j];
    s->controls_changed = 1;
  }
  io[IO_SET_ACTION] = 0;
}

/* Simulator.advance(t_pause) with the soft contact, as far as C goes (see the top). */
static int run_soft(hop_member* e) {
  mjModel* m = e->m;
  mjData* d = e->d;
  const hop_const* c = e->c;
  hop_state* s = e->s;
  double* bufs = e->bufs;
  double* io = e->io;
  double t_pause = io[IO_T_PAUSE];
  while (d->time < t_pause) {
    int code = hop_advance(m, d, c, s, bufs, e->ring_t, e->ring_s, t_pause, 1L << 62, 0);
    if (code == RUNNING) continue;
    if (code == TOUCHDOWN) {
      hop_land_touchdown(m, d, c, s, bufs);
    } else if (code == LIFTOFF) {
      hop_land_liftoff(m, d, c, s, bufs);
      return STRIDE;
    } else if (code == LIFTOFF_HERE) {
      hop_land_here(m, d, c, s, bufs);
      return STRIDE;
    } else if (code == AIRBORNE) {
      return STRIDE;
    } else if (code != SPLIT) {
      return code; /* HEALTH: a fall or an instability, Python's to name */
    }
    /* a touchdown or a split stance landed (Simulator._advance_captured after land) */
    if (hop_flagged(m, d)) return HEALTH;
    s->t_step = d->time;
    io[IO_N_EVENTS] += 1.0;
    if (io[IO_N_EVENTS] >= io[IO_MAX_EVENTS]) return NO_PROGRESS;
  }
  return RUNNING;
}

/* Simulator.advance(t_pause) with the rigid contact (RigidSimulator), as far as C goes: the
 * flight on the core to the touchdown, landed there, the impact map, the pinned stance to the
 * lift-off, landed (STRIDE: x_G in the hop_rigid), a slip, an instability or a fall. */
static int run_rigid(hop_member* e) {
  mjModel* m = e->m;
  mjData* d = e->d;
  const hop_const* c = e->c;
  hop_state* s = e->s;
  hop_rigid* r = e->rigid;
  double* io = e->io;
  double t_pause = io[IO_T_PAUSE];
  while (d->time < t_pause) {
    if (s->phase == 1) {
      int code = hop_rigid_stance(m, d, c, s, r, t_pause, 1L << 62);
      if (code == RUNNING) continue;
      return code; /* STRIDE, SLIP, UNSTABLE, HEALTH: Python's */
    }
    int code = hop_advance(m, d, c, s, e->bufs, e->ring_t, e->ring_s, t_pause, 1L << 62, 0);
    if (code == RUNNING) continue;
    if (code != TOUCHDOWN) return code;
    hop_land_touchdown(m, d, c, s, e->bufs);
    if (hop_flagged(m, d)) return HEALTH;
    s->t_step = d->time;
    if (hop_rigid_impact(m, d, c, s, r) == SLIP) return SLIP;
    io[IO_N_EVENTS] += 1.0;
    if (io[IO_N_EVENTS] >= io[IO_MAX_EVENTS]) return NO_PROGRESS;
  }
  return RUNNING;
}

static void run_member(hop_member* e) {
  double* io = e->io;
  current = e;
  if (io[IO_SET_ACTION] != 0.0) apply_action(e);
  switch (e->contact) {
    case 0:
      io[IO_CODE] = run_soft(e);
      break;
    case 1:
      io[IO_CODE] = run_rigid(e);
      break;
    default:
      io[IO_CODE] = -1;
  }
  observe(e);
  current = 0;
}

typedef struct {
  hop_member* members;
  const int* idx;
  int n;
  int next;
} hop_job;

typedef struct {
  hop_job* job;
  int index;
} hop_worker;

static void* worker(void* arg) {
  hop_worker* w = arg;
  hop_job* job = w->job;
  int i;
  while ((i = __atomic_fetch_add(&job->next, 1, __ATOMIC_RELAXED)) < job->n) {
    hop_member* e = &job->members[job->idx ? job->idx[i] : i];
    run_member(e);
    ((double*)e->io)[IO_THREAD] = w->index;
  }
  return 0;
}

/* The worker threads, kept between calls: started on first use and grown on demand, each
 * waiting for the next job (a generation count) and taking part if its index is within the
 * job's threads. After a fork the child has none (pthread_atfork): it starts its own. A call
 * that finds the pool in use (a call from another thread) starts threads of its own. */
static struct {
  pthread_mutex_t mu, busy;
  pthread_cond_t go, done;
  int size, want, active, atfork;
  long generation;
  long start[MAX_THREADS + 1]; /* the generation a worker was started at */
  hop_job* job;
} pool = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER,
          PTHREAD_COND_INITIALIZER};

static void* pool_worker(void* arg) {
  int index = (int)(intptr_t)arg;
  pthread_mutex_lock(&pool.mu);
  long seen = pool.start[index];
  for (;;) {
    while (pool.generation == seen) pthread_cond_wait(&pool.go, &pool.mu);
    seen = pool.generation;
    if (index > pool.want) continue;
    hop_worker w = {pool.job, index};
    pthread_mutex_unlock(&pool.mu);
    worker(&w);
    pthread_mutex_lock(&pool.mu);
    if (--pool.active == 0) pthread_cond_signal(&pool.done);
  }
  return 0;
}

static void pool_prepare(void) {
  pthread_mutex_lock(&pool.busy);
  pthread_mutex_lock(&pool.mu);
}

static void pool_parent(void) {
  pthread_mutex_unlock(&pool.mu);
  pthread_mutex_unlock(&pool.busy);
}

static void pool_child(void) {
  pthread_mutex_init(&pool.mu, 0);
  pthread_mutex_init(&pool.busy, 0);
  pthread_cond_init(&pool.go, 0);
  pthread_cond_init(&pool.done, 0);
  pool.size = pool.want = pool.active = 0;
  pool.job = 0;
}

/* Run the job on the pool's first `extra` workers and the calling thread (the pool is ours:
 * pool.busy is held). */
static void run_on_pool(hop_job* job, int extra) {
  pthread_mutex_lock(&pool.mu);
  if (!pool.atfork) pool.atfork = pthread_atfork(pool_prepare, pool_parent, pool_child) == 0;
  while (pool.size < extra) {
    pthread_t t;
    pool.start[pool.size + 1] = pool.generation;
    if (pthread_create(&t, 0, pool_worker, (void*)(intptr_t)(pool.size + 1)) != 0) break;
    pthread_detach(t);
    pool.size++;
  }
  pool.job = job;
  pool.want = pool.active = extra < pool.size ? extra : pool.size;
  pool.generation++;
  pthread_cond_broadcast(&pool.go);
  pthread_mutex_unlock(&pool.mu);
  hop_worker self = {job, 0};
  worker(&self);
  pthread_mutex_lock(&pool.mu);
  while (pool.active > 0) pthread_cond_wait(&pool.done, &pool.mu);
  pool.job = 0;
  pthread_mutex_unlock(&pool.mu);
}

/* Run the job on `extra` threads started for it and the calling thread. */
static void run_on_own(hop_job* job, int extra) {
  pthread_t threads[MAX_THREADS];
  hop_worker workers[MAX_THREADS + 1];
  int started = 0;
  for (int k = 0; k <= extra; k++) workers[k] = (hop_worker){job, k};
  for (; started < extra; started++)
    if (pthread_create(&threads[started], 0, worker, &workers[started + 1]) != 0) break;
  worker(&workers[0]);
  for (int k = 0; k < started; k++) pthread_join(threads[k], 0);
}

/* Run the n members idx[0..n) (idx NULL: 0..n) each to its t_pause or a code for Python, on
 * up to n_threads threads, the calling one included; a member goes to the next free thread. */
void hop_fleet_step(hop_member* members, const int* idx, int n, int n_threads) {
  void (*previous)(const char*) = mju_user_warning;
  mju_user_warning = on_warning;
  hop_job job = {members, idx, n, 0};
  int extra = (n_threads < n ? n_threads : n) - 1;
  if (extra > MAX_THREADS) extra = MAX_THREADS;
  if (extra < 1) {
    hop_worker self = {&job, 0};
    worker(&self);
  } else if (pthread_mutex_trylock(&pool.busy) == 0) {
    run_on_pool(&job, extra);
    pthread_mutex_unlock(&pool.busy);
  } else {
    run_on_own(&job, extra);
  }
  mju_user_warning = previous;
}

/* Observe the n members idx[0..n) at their current state (after Python has stepped them). */
void hop_fleet_observe(hop_member* members, const int* idx, int n) {
  for (int i = 0; i < n; i++) observe(&members[idx ? idx[i] : i]);
}
