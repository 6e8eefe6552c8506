/* hitchdyn C interface: plain structs, status codes, caller-owned memory.
 *
 * For C-only controller toolchains. Every function returns an hd_status (0 = HD_OK), never
 * allocates, never throws, and leaves its outputs untouched on failure. Units are SI
 * (m, s, kg, rad, N/rad); state x = [v, r, phi, theta], steer delta = [delta_f, delta_r, delta_t].
 * Matrices are row-major. Link hitchdyn::hitchdyn_c.
 */
#ifndef HITCHDYN_C_H
#define HITCHDYN_C_H

#ifdef __cplusplus
extern "C" {
#endif

/* Same values as hitchdyn::Status. */
typedef enum hd_status {
  HD_OK = 0,
  HD_INVALID_PARAMETER = 1,
  HD_INVALID_SPEED = 2,
  HD_INVALID_STATE = 3,
  HD_HITCH_ANGLE_LIMIT = 4,
  HD_INVALID_INPUT = 5,
  HD_INVALID_TIME_STEP = 6,
  HD_NON_FINITE = 7,
  HD_NO_EQUILIBRIUM = 8,
  HD_NOT_CONVERGED = 9,
  HD_INVALID_ARGUMENT = 10,
  HD_SINGULAR_MATRIX = 11
} hd_status;

typedef enum hd_model_kind { HD_MODEL_LINEAR = 0, HD_MODEL_NONLINEAR = 1, HD_MODEL_EXACT = 2 } hd_model_kind;

/* The parameter set, SI, names as in SAE 2003-01-1321. */
typedef struct hd_params {
  double m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct;
} hd_params;

/* Result of a validation: the field that failed (hd_field_name), its value and the bound. */
typedef struct hd_check {
  int status; /* hd_status */
  int field;  /* 0 none, 1 m1 ... 12 Ct, 13 l2 = a2 + b2, 14 u */
  double value;
  double bound;
} hd_check;

/* A model: caller-owned; set up by hd_model_init. */
typedef struct hd_model {
  int kind;  /* hd_model_kind */
  int ready; /* 1 after a successful hd_model_init */
  double u;  /* forward speed [m/s] */
  hd_params p;
} hd_model;

const char* hd_status_message(int status);
const char* hd_field_name(int field);

/* Validate parameters and speed; fills *check (may be NULL). */
hd_status hd_validate(const hd_params* p, double u, hd_check* check);

/* Set up a model of `kind` for (p, u); validates once. On failure *m is untouched. */
hd_status hd_model_init(hd_model* m, int kind, const hd_params* p, double u, hd_check* check);

/* x_dot of the model at (x, delta). */
hd_status hd_derivatives(const hd_model* m, const double x[4], const double delta[3], double xdot[4]);

/* One RK4 step of length dt [s], steer held constant. */
hd_status hd_step(const hd_model* m, const double x[4], const double delta[3], double dt, double x_next[4]);

/* Jacobians: J_x (4x4) and J_delta (4x3), row-major. */
hd_status hd_jacobians(const hd_model* m, const double x[4], const double delta[3], double J_x[16], double J_delta[12]);

/* Steady state [v, r, 0, theta] for constant steer on the physical branch. On HD_NO_EQUILIBRIUM,
 * *s_fold (may be NULL) gets the fraction of delta at which the branch folds. */
hd_status hd_equilibrium(const hd_model* m, const double delta[3], double x[4], double* s_fold);

#ifdef __cplusplus
}
#endif

#endif /* HITCHDYN_C_H */
