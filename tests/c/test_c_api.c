/* A C program that uses hitchdyn's C interface: validation, model step, Jacobians, equilibrium. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <hitchdyn/hitchdyn_c.h>

static int failures = 0;
#define EXPECT(cond)                                                     \
  do {                                                                   \
    if (!(cond)) {                                                       \
      fprintf(stderr, "%s:%d: EXPECT failed: %s\n", __FILE__, __LINE__, #cond); \
      ++failures;                                                        \
    }                                                                    \
  } while (0)

int main(void) {
  const hd_params p = {1800, 3000, 1.25, 1.55, 2.6, 1200, 1900, 3.2, 0.35, 1.6e5, 1.8e5, 1.2e5};
  hd_check chk;
  hd_model m;
  memset(&m, 0, sizeof m);

  /* a bad field is named, with its value and bound, and the model stays unset */
  hd_params bad = p;
  bad.m2 = -3.0;
  EXPECT(hd_model_init(&m, HD_MODEL_NONLINEAR, &bad, 30.0, &chk) == HD_INVALID_PARAMETER);
  EXPECT(strcmp(hd_field_name(chk.field), "m2") == 0 && chk.value == -3.0 && chk.bound == 0.0);
  EXPECT(m.ready == 0);
  bad = p;
  bad.b2 = -4.0;
  EXPECT(hd_validate(&bad, 30.0, &chk) == HD_INVALID_PARAMETER && strcmp(hd_field_name(chk.field), "b2") == 0);
  EXPECT(hd_validate(&p, 0.1, &chk) == HD_INVALID_SPEED && strcmp(hd_field_name(chk.field), "u") == 0);
  EXPECT(hd_model_init(&m, 7, &p, 30.0, NULL) == HD_INVALID_ARGUMENT);

  /* a step of an uninitialised model is refused */
  double x[4] = {0, 0, 0, 0}, xn[4] = {9, 9, 9, 9};
  const double d[3] = {0.01, 0.0, 0.0};
  EXPECT(hd_step(&m, x, d, 1e-3, xn) == HD_INVALID_ARGUMENT && xn[0] == 9.0);

  EXPECT(hd_model_init(&m, HD_MODEL_NONLINEAR, &p, 30.0, &chk) == HD_OK && m.ready == 1);
  /* 1 s of steering at 1 kHz */
  for (int k = 0; k < 1000; ++k) {
    EXPECT(hd_step(&m, x, d, 1e-3, xn) == HD_OK);
    memcpy(x, xn, sizeof x);
  }
  EXPECT(x[1] > 0.0 && x[3] != 0.0 && isfinite(x[0]));
  printf("after 1 s: v=%.4f m/s r=%.4f rad/s phi=%.4f rad/s theta=%.5f rad\n", x[0], x[1], x[2], x[3]);
  /* bad inputs: status, output untouched */
  const double nan_state[4] = {NAN, 0, 0, 0};
  memcpy(xn, x, sizeof x);
  EXPECT(hd_step(&m, nan_state, d, 1e-3, xn) == HD_INVALID_STATE && xn[0] == x[0]);
  EXPECT(hd_step(&m, x, d, -1.0, xn) == HD_INVALID_TIME_STEP);
  const double jack[4] = {0, 0, 0, 1.5708};
  EXPECT(hd_step(&m, jack, d, 1e-3, xn) == HD_HITCH_ANGLE_LIMIT);
  EXPECT(strcmp(hd_status_message(HD_HITCH_ANGLE_LIMIT), "hitch angle at or beyond its limit") == 0);

  /* Jacobians at straight running equal the linear model's A */
  hd_model lin;
  EXPECT(hd_model_init(&lin, HD_MODEL_LINEAR, &p, 30.0, NULL) == HD_OK);
  double J[16], Jd[12], A[16], B[12];
  const double zero4[4] = {0, 0, 0, 0}, zero3[3] = {0, 0, 0};
  EXPECT(hd_jacobians(&m, zero4, zero3, J, Jd) == HD_OK);
  EXPECT(hd_jacobians(&lin, zero4, zero3, A, B) == HD_OK);
  double err = 0.0;
  for (int i = 0; i < 16; ++i) err = fmax(err, fabs(J[i] - A[i]));
  EXPECT(err < 1e-9);
  EXPECT(A[3 * 4 + 2] == 1.0); /* theta_dot = phi, row-major */

  /* equilibrium and fold */
  double xe[4];
  EXPECT(hd_model_init(&m, HD_MODEL_NONLINEAR, &p, 20.0 / 3.6, NULL) == HD_OK);
  const double d5[3] = {0.05, 0.0, 0.0};
  EXPECT(hd_equilibrium(&m, d5, xe, NULL) == HD_OK && xe[1] > 0 && xe[0] > 0 && xe[3] < 0);
  double xdot[4];
  EXPECT(hd_derivatives(&m, xe, d5, xdot) == HD_OK && fabs(xdot[0]) + fabs(xdot[1]) + fabs(xdot[2]) < 1e-9);
  double s_fold = 0.0;
  const double d30[3] = {0.3, 0.0, 0.0};
  EXPECT(hd_model_init(&m, HD_MODEL_NONLINEAR, &p, 60.0 / 3.6, NULL) == HD_OK);
  EXPECT(hd_equilibrium(&m, d30, xe, &s_fold) == HD_NO_EQUILIBRIUM && s_fold > 0.1 && s_fold < 1.0);
  printf("fold at %.3f of delta_f = 0.3 rad at 60 km/h\n", s_fold);

  printf("test_c_api: %d failed\n", failures);
  return failures == 0 ? 0 : 1;
}
