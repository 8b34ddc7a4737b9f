/* The few MuJoCo calls graspd's physics uses, behind a narrow C interface.
 *
 * Compiled by build.rs against the headers of the MuJoCo PyPI wheel; the library itself
 * (libmujoco.so) is opened with dlopen at run time, so the graspd binary starts without
 * it and no MuJoCo struct layout is copied into Rust: every field access happens here.
 *
 * MuJoCo reports fatal errors through mju_user_error (its default prints and calls
 * exit). The shim installs a handler that records the message and longjmps back to the
 * shim call that entered MuJoCo; warnings are recorded, never printed (stdout may carry
 * JSON). */
#include <dlfcn.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

typedef mjSpec *(*parse_fn)(const char *, const mjVFS *, char *, int);
typedef mjModel *(*compile_fn)(mjSpec *, const mjVFS *);
typedef void (*delete_spec_fn)(mjSpec *);
typedef mjData *(*make_data_fn)(const mjModel *);
typedef void (*delete_data_fn)(mjData *);
typedef void (*delete_model_fn)(mjModel *);
typedef void (*step_fn)(const mjModel *, mjData *);
typedef int (*name2id_fn)(const mjModel *, int, const char *);
typedef void (*contact_force_fn)(const mjModel *, const mjData *, int, mjtNum *);
typedef const char *(*version_fn)(void);
typedef const char *(*spec_error_fn)(mjSpec *);
typedef void (*handler_fn)(const char *);

static struct {
  void *lib;
  parse_fn parse;
  compile_fn compile;
  delete_spec_fn delete_spec;
  spec_error_fn spec_error;
  make_data_fn make_data;
  delete_data_fn delete_data;
  delete_model_fn delete_model;
  step_fn step;
  step_fn forward;
  step_fn kinematics;
  name2id_fn name2id;
  contact_force_fn contact_force;
  version_fn version;
} api;

static _Thread_local jmp_buf *armed;
static _Thread_local char last_error[512];
static _Thread_local char last_warning[512];

static void on_error(const char *msg) {
  snprintf(last_error, sizeof last_error, "%s", msg);
  if (armed) longjmp(*armed, 1);
  /* Not inside a shim call: nothing can unwind; MuJoCo would exit anyway. */
  fprintf(stderr, "MuJoCo error outside a graspd call: %s\n", msg);
  abort();
}

static void on_warning(const char *msg) {
  snprintf(last_warning, sizeof last_warning, "%s", msg);
}

static void copy_error(char *err, int errlen, const char *msg) {
  if (err && errlen > 0) snprintf(err, (size_t)errlen, "%s", msg);
}

#define LOAD(field, type, name)                                            \
  do {                                                                     \
    api.field = (type)dlsym(lib, name);                                    \
    if (!api.field) {                                                      \
      snprintf(err, (size_t)errlen, "%s has no symbol %s", path, name);    \
      dlclose(lib);                                                        \
      return 1;                                                            \
    }                                                                      \
  } while (0)

/* Opens the library at `path` once (later calls return 0 if already open). */
int gmj_open(const char *path, char *err, int errlen) {
  if (api.lib) return 0;
  void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
  if (!lib) {
    const char *why = dlerror();
    copy_error(err, errlen, why ? why : "dlopen failed");
    return 1;
  }
  LOAD(parse, parse_fn, "mj_parseXMLString");
  LOAD(compile, compile_fn, "mj_compile");
  LOAD(delete_spec, delete_spec_fn, "mj_deleteSpec");
  LOAD(spec_error, spec_error_fn, "mjs_getError");
  LOAD(make_data, make_data_fn, "mj_makeData");
  LOAD(delete_data, delete_data_fn, "mj_deleteData");
  LOAD(delete_model, delete_model_fn, "mj_deleteModel");
  LOAD(step, step_fn, "mj_step");
  LOAD(forward, step_fn, "mj_forward");
  LOAD(kinematics, step_fn, "mj_kinematics");
  LOAD(name2id, name2id_fn, "mj_name2id");
  LOAD(contact_force, contact_force_fn, "mj_contactForce");
  LOAD(version, version_fn, "mj_versionString");
  handler_fn *user_error = (handler_fn *)dlsym(lib, "mju_user_error");
  handler_fn *user_warning = (handler_fn *)dlsym(lib, "mju_user_warning");
  if (!user_error || !user_warning) {
    copy_error(err, errlen, "the library has no mju_user_error/mju_user_warning");
    dlclose(lib);
    return 1;
  }
  *user_error = on_error;
  *user_warning = on_warning;
  api.lib = lib;
  return 0;
}

const char *gmj_version(void) { return api.lib ? api.version() : ""; }

/* The MuJoCo version the shim was compiled against (mjVERSION_HEADER). */
int gmj_header_version(void) { return mjVERSION_HEADER; }

const char *gmj_last_warning(void) { return last_warning; }

typedef struct gmj_sim {
  mjModel *m;
  mjData *d;
} gmj_sim;

/* Parses and compiles an MJCF document; NULL with the reason in `err` on failure. */
gmj_sim *gmj_load(const char *xml, char *err, int errlen) {
  if (!api.lib) {
    copy_error(err, errlen, "MuJoCo is not loaded");
    return NULL;
  }
  jmp_buf env;
  mjSpec *volatile spec = NULL;
  mjModel *volatile m = NULL;
  jmp_buf *outer = armed;
  if (setjmp(env)) {
    armed = outer;
    copy_error(err, errlen, last_error);
    return NULL;
  }
  armed = &env;
  spec = api.parse(xml, NULL, err, errlen);
  if (!spec) {
    armed = outer;
    return NULL;
  }
  m = api.compile(spec, NULL);
  if (!m) {
    copy_error(err, errlen, api.spec_error(spec));
    api.delete_spec(spec);
    armed = outer;
    return NULL;
  }
  api.delete_spec(spec);
  mjData *d = api.make_data(m);
  armed = outer;
  if (!d) {
    api.delete_model(m);
    copy_error(err, errlen, "mj_makeData failed");
    return NULL;
  }
  gmj_sim *s = (gmj_sim *)malloc(sizeof *s);
  if (!s) {
    api.delete_data(d);
    api.delete_model(m);
    copy_error(err, errlen, "out of memory");
    return NULL;
  }
  s->m = m;
  s->d = d;
  return s;
}

void gmj_free(gmj_sim *s) {
  if (!s) return;
  api.delete_data(s->d);
  api.delete_model(s->m);
  free(s);
}

/* kind: 0 body, 1 joint, 2 geom, 3 actuator. -1 if there is no such name. */
int gmj_id(const gmj_sim *s, int kind, const char *name) {
  static const int types[4] = {mjOBJ_BODY, mjOBJ_JOINT, mjOBJ_GEOM, mjOBJ_ACTUATOR};
  if (kind < 0 || kind > 3) return -1;
  return api.name2id(s->m, types[kind], name);
}

int gmj_ngeom(const gmj_sim *s) { return s->m->ngeom; }
int gmj_geom_body(const gmj_sim *s, int geom) { return s->m->geom_bodyid[geom]; }
int gmj_joint_qposadr(const gmj_sim *s, int joint) { return s->m->jnt_qposadr[joint]; }
int gmj_joint_dofadr(const gmj_sim *s, int joint) { return s->m->jnt_dofadr[joint]; }
int gmj_body_mocapid(const gmj_sim *s, int body) { return s->m->body_mocapid[body]; }
double gmj_body_mass(const gmj_sim *s, int body) { return s->m->body_mass[body]; }
double gmj_timestep(const gmj_sim *s) { return s->m->opt.timestep; }
double gmj_time(const gmj_sim *s) { return s->d->time; }

static int diverged(const mjData *d) {
  return d->warning[mjWARN_BADQACC].number + d->warning[mjWARN_BADQVEL].number +
         d->warning[mjWARN_BADQPOS].number;
}

/* Steps `n` times. 0: fine; 1: the state diverged (MuJoCo reset it); 2: an error
 * (its message in `err`). */
int gmj_step(gmj_sim *s, int n, char *err, int errlen) {
  jmp_buf env;
  jmp_buf *outer = armed;
  if (setjmp(env)) {
    armed = outer;
    copy_error(err, errlen, last_error);
    return 2;
  }
  armed = &env;
  for (int i = 0; i < n; i++) api.step(s->m, s->d);
  armed = outer;
  if (diverged(s->d)) {
    copy_error(err, errlen, last_warning);
    return 1;
  }
  return 0;
}

/* Recomputes positions and contacts for the current state (after setting qpos). */
int gmj_forward(gmj_sim *s, char *err, int errlen) {
  jmp_buf env;
  jmp_buf *outer = armed;
  if (setjmp(env)) {
    armed = outer;
    copy_error(err, errlen, last_error);
    return 2;
  }
  armed = &env;
  api.forward(s->m, s->d);
  armed = outer;
  return 0;
}

/* Body poses only (mj_kinematics) for the current qpos and mocap poses: no forces, no
 * contacts, no integration. Cannot fail. */
void gmj_kinematics(gmj_sim *s) { api.kinematics(s->m, s->d); }

/* The noslip solver's iterations (0 turns it off). */
void gmj_set_noslip(gmj_sim *s, int iterations) { s->m->opt.noslip_iterations = iterations; }

/* Advances the clock without stepping. */
void gmj_add_time(gmj_sim *s, double dt) { s->d->time += dt; }

void gmj_set_mocap(gmj_sim *s, int mocap, const double pos[3], const double quat[4]) {
  memcpy(s->d->mocap_pos + 3 * mocap, pos, 3 * sizeof(double));
  memcpy(s->d->mocap_quat + 4 * mocap, quat, 4 * sizeof(double));
}

void gmj_set_ctrl(gmj_sim *s, int actuator, double value) { s->d->ctrl[actuator] = value; }

/* World pose of a body: position and quaternion (w, x, y, z). */
void gmj_body_pose(const gmj_sim *s, int body, double pos[3], double quat[4]) {
  memcpy(pos, s->d->xpos + 3 * body, 3 * sizeof(double));
  memcpy(quat, s->d->xquat + 4 * body, 4 * sizeof(double));
}

double gmj_qpos(const gmj_sim *s, int adr) { return s->d->qpos[adr]; }
double gmj_qvel(const gmj_sim *s, int adr) { return s->d->qvel[adr]; }
void gmj_set_qpos(gmj_sim *s, int adr, double v) { s->d->qpos[adr] = v; }
void gmj_set_qvel(gmj_sim *s, int adr, double v) { s->d->qvel[adr] = v; }

int gmj_ncon(const gmj_sim *s) { return s->d->ncon; }

/* Contact `i`: its two geoms (-1 for a flex), the contact point, the contact normal
 * (unit, world, pointing from geom[0] to geom[1]) and the force geom[0] exerts on geom[1]
 * in world coordinates (zero if the contact is not active). Returns the penetration
 * distance (negative when penetrating). */
double gmj_contact(const gmj_sim *s, int i, int geoms[2], double pos[3], double normal[3],
                   double force[3]) {
  const mjContact *c = s->d->contact + i;
  geoms[0] = c->geom[0];
  geoms[1] = c->geom[1];
  memcpy(pos, c->pos, 3 * sizeof(double));
  memcpy(normal, c->frame, 3 * sizeof(double));
  force[0] = force[1] = force[2] = 0.0;
  if (c->efc_address >= 0 && !c->exclude) {
    mjtNum f[6];
    api.contact_force(s->m, s->d, i, f);
    /* Rows of `frame` are the contact axes (normal first) in world coordinates. */
    for (int k = 0; k < 3; k++)
      force[k] = f[0] * c->frame[k] + f[1] * c->frame[3 + k] + f[2] * c->frame[6 + k];
  }
  return c->dist;
}
