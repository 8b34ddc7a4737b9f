/* The shim's interface in a build without MuJoCo (build.rs could not fetch the wheel):
 * gmj_open answers 2 ("not built") so graspd reports how to get MuJoCo; nothing else is
 * ever reached, because no simulation can be loaded. */
#include <stddef.h>

typedef struct gmj_sim gmj_sim;

int gmj_open(const char *path, char *err, int errlen) {
  (void)path;
  if (err && errlen > 0) err[0] = 0;
  return 2;
}
const char *gmj_version(void) { return ""; }
int gmj_header_version(void) { return 0; }
gmj_sim *gmj_load(const char *xml, char *err, int errlen) {
  (void)xml;
  if (err && errlen > 0) err[0] = 0;
  return NULL;
}
void gmj_free(gmj_sim *s) { (void)s; }
int gmj_id(const gmj_sim *s, int kind, const char *name) { (void)s; (void)kind; (void)name; return -1; }
int gmj_ngeom(const gmj_sim *s) { (void)s; return 0; }
int gmj_geom_body(const gmj_sim *s, int g) { (void)s; (void)g; return -1; }
int gmj_joint_qposadr(const gmj_sim *s, int j) { (void)s; (void)j; return 0; }
int gmj_joint_dofadr(const gmj_sim *s, int j) { (void)s; (void)j; return 0; }
int gmj_body_mocapid(const gmj_sim *s, int b) { (void)s; (void)b; return -1; }
double gmj_body_mass(const gmj_sim *s, int b) { (void)s; (void)b; return 0.0; }
double gmj_timestep(const gmj_sim *s) { (void)s; return 0.0; }
double gmj_time(const gmj_sim *s) { (void)s; return 0.0; }
int gmj_step(gmj_sim *s, int n, char *err, int errlen) { (void)s; (void)n; if (err && errlen > 0) err[0] = 0; return 2; }
int gmj_forward(gmj_sim *s, char *err, int errlen) { (void)s; if (err && errlen > 0) err[0] = 0; return 2; }
void gmj_set_mocap(gmj_sim *s, int m, const double *p, const double *q) { (void)s; (void)m; (void)p; (void)q; }
void gmj_kinematics(gmj_sim *s) { (void)s; }
void gmj_set_noslip(gmj_sim *s, int i) { (void)s; (void)i; }
void gmj_add_time(gmj_sim *s, double dt) { (void)s; (void)dt; }
void gmj_set_ctrl(gmj_sim *s, int a, double v) { (void)s; (void)a; (void)v; }
void gmj_body_pose(const gmj_sim *s, int b, double *p, double *q) { (void)s; (void)b; (void)p; (void)q; }
double gmj_qpos(const gmj_sim *s, int a) { (void)s; (void)a; return 0.0; }
double gmj_qvel(const gmj_sim *s, int a) { (void)s; (void)a; return 0.0; }
void gmj_set_qpos(gmj_sim *s, int a, double v) { (void)s; (void)a; (void)v; }
void gmj_set_qvel(gmj_sim *s, int a, double v) { (void)s; (void)a; (void)v; }
int gmj_ncon(const gmj_sim *s) { (void)s; return 0; }
double gmj_contact(const gmj_sim *s, int i, int *g, double *p, double *n, double *f) {
  (void)s; (void)i; (void)g; (void)p; (void)n; (void)f; return 0.0;
}
